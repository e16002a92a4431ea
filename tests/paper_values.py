"""Numbers from the papers' tables, in SI, each citing its source.

Tests compare the MultibodyPlant against these; they are deliberately typed in again
here rather than read from the URDFs, so that a wrong URDF is caught.
"""

import math

G = 9.81  # m/s^2; paper 000 Table 1, paper 001 eq. (15)

# Paper 000 (Liao et al. 2020), Table 1.
CUBE1D = dict(
    m_P=0.723,  # kg
    m_w=0.162,  # kg
    I_PO=1.37e-2,  # kg m^2, body about the axle
    I_w=0.3267e-3,  # kg m^2, wheel about its axis
    l_w=0.11,  # m
    l_P=0.095,  # m
    C_P=1.02e-3,
    C_w=0.6e-3,
    K_t=38.6e-3,
    R_m=0.8158,
    K_e=1.78e-2,
    n=30,
)

# Paper 003 (Bobrow et al. 2021), Table 1; the transverse wheel moment is the project's
# physical replacement of Table 1's 4.00e-5 (docs/paper-notes.md).
USP = dict(
    l=0.15,  # m
    m_s=0.40,  # kg
    m_w=0.15,  # kg
    I_s=2.00e-3,  # kg m^2
    I_wxx=1.25e-4,  # kg m^2
    I_wyy_table=4.00e-5,  # kg m^2, as printed (non-physical)
    I_wyy=1.25e-4 / 2 + 0.15 * 0.005**2 / 12,  # kg m^2, used (thin disc, 5 mm)
)

# Paper 003 Table 2 (friction, eq. 76).
USP_FRICTION = dict(tau_c=2.46e-3, b_w=1.06e-5, c_d=1.70e-8)


def usp_Ibar_c(I_wyy=USP["I_wyy"]):
    """Paper 003 eqs. (57)-(58): diagonal and off-diagonal of Ibar_c (wheels' axial removed)."""
    p = USP
    diag = p["I_s"] + 2 * I_wyy + (p["m_s"] + 2 * p["m_w"]) * p["l"] ** 2 / 2
    off = -(p["m_s"] + p["m_w"]) * p["l"] ** 2 / 4
    return diag, off


def usp_m_g_rc():
    """m_c g |r_c| = mbar_c g l sqrt(3) / 2 (paper 003 eqs. 63-65, 73)."""
    p = USP
    return (p["m_s"] + 2 * p["m_w"]) * G * p["l"] * math.sqrt(3) / 2

"""The Bode figure of the identification, like paper 001 Fig. 8."""

from pathlib import Path
from typing import Optional, Tuple

import numpy as np

from ...scenario.schema import diagrams_dir
from ...viz.figures import save_figure
from .model import OUTPUT_UNITS, edge_frf
from .result import SysidResult
from .run import run_sysid


def plot_bode(result: SysidResult, path, output: str = "theta_dot", title: Optional[str] = None) -> Path:
    """Paper Fig. 8 for ``output`` (default G_2): |G_hat| (green), sigma_G total (red),
    sigma_G noise (light blue), the fitted model (blue markers), |G_hat - G(eta)| (purple
    markers), in dB over frequency; below, the phase of G_hat and of the model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frf = result.frf
    i = frf.index(output)
    k = frf.freqs_hz > 0  # a log axis: the DC line is left out
    f = frf.freqs_hz[k]
    G = frf.G[i, k]
    Gm = edge_frf(result.fit.ratios, f, frf.sample_time, [output])[0]

    def db(x):
        return 20 * np.log10(np.abs(x))

    fig, (ax, axp) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True,
                                  gridspec_kw={"height_ratios": [3, 1.3]})
    ax.semilogx(f, db(G), "-", color="tab:green", lw=2, label=r"$\hat G$ (measured FRF)")
    if frf.var_total is not None:
        ax.semilogx(f, 10 * np.log10(frf.var_total[i, k]), "-", color="tab:red", lw=1.5,
                    label=r"$\hat\sigma_{G}$ total (noise + nonlinear)")
    if frf.var_noise is not None:
        ax.semilogx(f, 10 * np.log10(frf.var_noise[i, k]), "-", color="lightskyblue", lw=1.5,
                    label=r"$\hat\sigma_{G,n}$ noise")
    ax.semilogx(f, db(Gm), "o", color="tab:blue", ms=4, mfc="none", label=r"$G(\hat\eta)$ ML fit")
    ax.semilogx(f, db(G - Gm), "s", color="tab:purple", ms=3, label=r"$|\hat G - G(\hat\eta)|$")
    ax.set_ylabel(f"magnitude [dB re 1 {OUTPUT_UNITS[output]}]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    name = {"theta": "G_1", "theta_dot": "G_2", "wheel_speed": "G_3"}[output]
    st = result.settings
    paper = "paper 001 Fig. 8" if output == "theta_dot" else "as paper 001 Fig. 8"
    ax.set_title(title or (f"{paper}: {result.spec.name} on its edge, ${name}$ "
                           f"(R = {st['realizations']}, P = {st['periods']}, "
                           f"{st['amplitude_A']:g} A per line)"), fontsize=10)
    axp.semilogx(f, np.degrees(np.unwrap(np.angle(G))), "-", color="tab:green", lw=2)
    axp.semilogx(f, np.degrees(np.unwrap(np.angle(Gm))), "o", color="tab:blue", ms=4, mfc="none")
    axp.set_ylabel("phase [deg]")
    axp.set_xlabel("frequency [Hz]")
    axp.grid(True, which="both", alpha=0.3)
    return save_figure(fig, path, dpi=120)


def make_figure(path, scenario=None, **kwargs) -> Tuple[Path, dict]:
    """The Bode figure (docs/figures/cubli_eth_sysid_bode.png when ``path`` says so) from
    ``scenario`` (default diagrams/cubli_eth_edge_sysid.yaml) with ``run_sysid``'s
    ``kwargs`` (default the paper's R = 4, P = 7, about a minute); returns (path,
    summary).  ``path`` is required: nothing is written into the source tree unasked."""
    if path is None:
        raise TypeError("make_figure: path is required (where to write the figure)")
    scenario = scenario or diagrams_dir() / "cubli_eth_edge_sysid.yaml"
    result = run_sysid(scenario, **kwargs)
    return plot_bode(result, Path(path)), result.summary()

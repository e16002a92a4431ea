"""Figure: tilt error of the three estimators while cubli_eth rocks +-20 deg at 2 Hz.

Run: .venv/bin/python docs/figures/estimator_rocking.py  (writes estimator_rocking.png)
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cubli_drake.experiments.estimator_study import run_estimator_study  # noqa: E402

LABELS = {
    "ahrs": "AHRS, one IMU (paper 000)",
    "complementary": "complementary, one IMU, lever arm removed (paper 003)",
    "multi_accelerometer": "six accelerometers, eqs. 34-36 (paper 001)",
}


def main():
    r = run_estimator_study("cubli_eth", "rocking", duration=7.0, seed=4)
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    t = r.scores["ahrs"].times
    ax0.plot(t, r.true_tilt_deg, "k")
    ax0.set_ylabel("hinge angle [deg]")
    ax0.set_title("cubli_eth on the hinge, rocked +-20 deg at 2 Hz, MPU-6050 noise")
    for name, s in r.scores.items():
        rms = s.rms_tilt_error_deg(after=2.0)  # 1 s after rocking starts
        ax1.plot(s.times, np.degrees(s.tilt_error), label=f"{LABELS[name]}: {rms:.2f} deg RMS")
    ax1.axvspan(0, 1.0, color="0.9")
    ax1.text(0.02, 0.95, "held still:\nbias window", transform=ax1.transAxes, va="top", fontsize=8)
    ax1.set_ylabel("tilt error [deg]")
    ax1.set_xlabel("time [s]")
    ax1.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    out = Path(__file__).with_suffix(".png")
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main()

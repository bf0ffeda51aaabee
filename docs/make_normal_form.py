"""Compare the coarse-mode Hopf normal forms with direct integration; writes the table and figure.

Run: ``/tmp/venv/bin/python docs/make_normal_form.py`` (about 10 s). Output:
``docs/normal_form_table.md`` (included in ``docs/normal_form.md``) and ``docs/normal_form.png``.
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from modelfit.model.rail import coarse_mode_limit_cycle  # noqa: E402
from modelfit.model.theory import (critical_activity, normal_form, onset_frequency,  # noqa: E402
                             paper_normal_form)

HERE = Path(__file__).parent
W = 1.0
NOISES = [1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3]
REL = [0.003, 0.01, 0.03, 0.1, 0.3, 1.0]          # (Pi - Pi_c) / Omega


def main():
    rows = []
    for d in NOISES:
        pic, om = critical_activity(d, omega1_sq=W), onset_frequency(d, omega1_sq=W)
        for rel in REL:
            delta = rel * om
            lc = coarse_mode_limit_cycle(pic + delta, d, omega1_sq=W)
            nf = normal_form(pic + delta, d, omega1_sq=W)
            pm = paper_normal_form(pic + delta, d, omega1_sq=W, version="main")
            pa = paper_normal_form(pic + delta, d, omega1_sq=W, version="appendix")
            rows.append((d, delta, rel, lc.amplitude, pm.amplitude, pa.amplitude, nf.amplitude,
                         lc.frequency, om, nf.frequency, lc.drift))
    rows = np.array(rows)
    lines = ["| D | Pi - Pi_c | (Pi-Pi_c)/Omega | measured amp. of m | paper main 2R "
             "| paper app. 2R | corrected | corrected/measured - 1 | measured freq. | Omega "
             "| corrected freq. |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r[0]:g} | {r[1]:.3g} | {r[2]:g} | {r[3]:.5f} | {r[4]:.4f} | {r[5]:.4f} "
                     f"| {r[6]:.5f} | {r[6] / r[3] - 1:+.2e} | {r[7]:.6f} | {r[8]:.6f} "
                     f"| {r[9]:.6f} |")
    (HERE / "normal_form_table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print("max |drift| of the measured amplitudes:", np.abs(rows[:, 10]).max())

    fig, axs = plt.subplots(1, 3, figsize=(15, 4.6))
    cols = plt.cm.viridis(np.linspace(0, 0.9, len(NOISES)))
    dd = np.geomspace(1e-6, 1, 200)
    for d, c in zip(NOISES, cols):
        sel = rows[:, 0] == d
        om = onset_frequency(d, omega1_sq=W)
        pic = critical_activity(d, omega1_sq=W)
        x = dd[dd <= om * 1.2]
        ax = axs[0]
        ax.loglog(rows[sel, 1], rows[sel, 3], "o", color=c, label=f"D={d:g}")
        ax.loglog(x, [normal_form(pic + e, d, omega1_sq=W).amplitude for e in x], "-", color=c)
        ax.loglog(x, [paper_normal_form(pic + e, d, omega1_sq=W).amplitude for e in x], "--",
                  color=c, lw=0.8)
        axs[1].loglog(rows[sel, 1] / W, np.abs(rows[sel, 6] / rows[sel, 3] - 1), "o-", color=c,
                      label=f"corrected, D={d:g}")
        axs[1].loglog(rows[sel, 1] / W, np.abs(rows[sel, 4] / rows[sel, 3] - 1), "x:", color=c)
        axs[2].plot(rows[sel, 2], rows[sel, 7] / om, "o", color=c, label=f"D={d:g}")
        axs[2].plot(rows[sel, 2], rows[sel, 9] / om, "-", color=c)
    axs[0].set(xlabel=r"$\Pi-\Pi_c$  ($\omega_1^2=1$)", ylabel="amplitude of m",
               title="markers: RK4 integration, solid: corrected,\ndashed: paper eq. (main text)")
    axs[0].legend(fontsize=8)
    axs[1].set(xlabel=r"$(\Pi-\Pi_c)/\omega_1^2$", ylabel="|prediction / measured - 1|",
               title="relative error: o corrected, x paper (main)")
    axs[1].loglog([1e-5, 1], [1e-5, 1], "k--", lw=0.8, label=r"$(\Pi-\Pi_c)/\omega_1^2$")
    axs[1].legend(fontsize=7)
    axs[2].set(xlabel=r"$(\Pi-\Pi_c)/\Omega$", ylabel=r"limit-cycle frequency / $\Omega$",
               xscale="log", title="markers: measured (zero crossings), solid: corrected")
    fig.tight_layout()
    fig.savefig(HERE / "normal_form.png", dpi=110)


if __name__ == "__main__":
    main()

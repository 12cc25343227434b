"""Reproduce the paper's Tables 2-3 and Figs. 3-9: STSMC, ASTSMC and the equal-slope ASTSMC
on the ``paper-nominal`` and ``paper-perturbed`` scenarios.

Prints, per joint, our RMS tracking error [deg] (the shared metric, computed from the true
state) beside the paper's, and writes into ``--out``:

* ``reproduction.json``: ``{"nominal": {"STSMC": [r1, r2, r3], "ASTSMC": [...],
  "ASTSMC-equal-slope": [...]}, "perturbed": {...}, "paper": {...}, "settings": {...}}``;
* ``tracking_nominal.png``, ``tracking_perturbed.png`` (Figs. 3 and 6, with zoomed insets),
  ``control_nominal.png``, ``control_perturbed.png`` (Figs. 4-5 and 7-8) and
  ``bhat_perturbed.png`` (Fig. 9).

Run: ``astsmc-reproduce --out DIR`` or ``python -m astsmc_eval.reproduce --out DIR``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from astsmc_baselines.smc import ASTSMC, STSMC
from astsmc_eval.cli import Parser, run
from astsmc_eval.io import check_out_dir, read_block, replace_block, write_json_atomic, write_with
from astsmc_eval.paper_results import PAPER_RMS_DEG
from astsmc_gym.evaluation import Rollout, rollout
from astsmc_gym.params import DT, U_MAX
from astsmc_gym.scenarios import get_scenario

__all__ = ["CASES", "CONTROLLERS", "main", "reproduce"]

CASES = {"nominal": "paper-nominal", "perturbed": "paper-perturbed"}
CONTROLLERS = {
    "STSMC": lambda dt: STSMC(dt=dt),
    "ASTSMC": lambda dt: ASTSMC(dt=dt),
    "ASTSMC-equal-slope": lambda dt: ASTSMC(n=STSMC().slope, dt=dt),
}
COLORS = {"STSMC": "tab:blue", "ASTSMC": "tab:red", "ASTSMC-equal-slope": "tab:green"}


def run_all(dt: float = DT, u_max: float = U_MAX, seed: int = 0) -> dict[str, dict[str, Rollout]]:
    """One recorded episode per case and controller."""
    return {
        case: {
            name: rollout(make(dt), scen, [seed], dt=dt, u_max=u_max, record=True) for name, make in CONTROLLERS.items()
        }
        for case, scen in CASES.items()
    }


def results_json(runs: dict[str, dict[str, Rollout]], dt: float, u_max: float) -> dict[str, Any]:
    """The reproduction.json content: our RMS per joint [deg], the paper's, and the settings."""
    scen = get_scenario(CASES["nominal"])
    out: dict[str, Any] = {
        case: {name: [float(x) for x in r.rms()[0]] for name, r in by_ctrl.items()} for case, by_ctrl in runs.items()
    }
    out["paper"] = PAPER_RMS_DEG
    out["settings"] = {
        "dt": dt,
        "duration": scen.duration,
        "u_max": u_max,
        "step_deg": float(scen.reference.target.low[0]),
    }
    return out


def format_table(res: dict[str, Any]) -> str:
    """Our RMS beside the paper's, per case and joint [deg]."""
    lines = []
    for case, table in (("nominal", "Table 2"), ("perturbed", "Table 3")):
        lines.append(f"{case} case (paper's {table}), RMS of the tracking error [deg]")
        lines.append(f"  {'joint':<6}{'STSMC':>9}{'paper':>9}{'ASTSMC':>9}{'paper':>9}{'ASTSMC n=1.5':>14}")
        for j in range(3):
            ours, paper = res[case], res["paper"][case]
            lines.append(
                f"  {j + 1:<6}{ours['STSMC'][j]:9.4f}{paper['STSMC'][j]:9.4f}{ours['ASTSMC'][j]:9.4f}"
                f"{paper['ASTSMC'][j]:9.4f}{ours['ASTSMC-equal-slope'][j]:14.4f}"
            )
    s = res["settings"]
    lines.append(
        f"settings: dt = {s['dt']} s, duration = {s['duration']} s, u_max = {s['u_max']} V, step = {s['step_deg']} deg"
    )
    return "\n".join(lines)


# ------------------------------------------------------------------------ figures
def _save(fig: Any, path: Path) -> None:
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))


def plot_tracking(by_ctrl: dict[str, Rollout], case: str, path: Path) -> None:
    """Fig. 3 / 6: the three joints' angles [deg] against time [s], with a zoomed inset."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True)
    any_run = next(iter(by_ctrl.values()))
    t = any_run.time
    for j, ax in enumerate(axes):
        ax.plot(t, any_run.theta_ref[0, :, j], "k--", lw=1.0, label="reference")
        for name, r in by_ctrl.items():
            ax.plot(t, r.theta[0, :, j], color=COLORS[name], lw=1.2, label=name)
        ax.set_ylabel(f"theta_{j + 1} [deg]")
        ax.grid(alpha=0.3)
        ins = ax.inset_axes([0.45, 0.12, 0.5, 0.5])
        for name, r in by_ctrl.items():
            ins.plot(t, r.theta[0, :, j], color=COLORS[name], lw=1.0)
        ins.plot(t, any_run.theta_ref[0, :, j], "k--", lw=0.8)
        final = any_run.theta_ref[0, -1, j]
        ins.set_xlim(0.5, 4.0)
        ins.set_ylim(final - 1.5, final + 0.5)
        ins.set_title("zoom: 0.5-4 s", fontsize=8)
        ins.tick_params(labelsize=7)
        ins.grid(alpha=0.3)
    axes[0].legend(loc="upper left", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"Tracking, {case} case (cf. the paper's Fig. {'3' if case == 'nominal' else '6'})")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def plot_control(by_ctrl: dict[str, Rollout], case: str, path: Path) -> None:
    """Figs. 4-5 / 7-8: the applied voltage [V] of each joint, STSMC and ASTSMC side by side."""
    import matplotlib.pyplot as plt

    names = ["STSMC", "ASTSMC"]
    fig, axes = plt.subplots(3, 2, figsize=(10, 7.5), sharex=True)
    for c, name in enumerate(names):
        r = by_ctrl[name]
        for j in range(3):
            ax = axes[j, c]
            ax.plot(r.time, r.u[0, :, j], color=COLORS[name], lw=0.9)
            ax.set_ylabel(f"u_{j + 1} [V]")
            ax.grid(alpha=0.3)
            ins = ax.inset_axes([0.5, 0.45, 0.45, 0.45])
            ins.plot(r.time, r.u[0, :, j], color=COLORS[name], lw=0.8)
            ins.set_xlim(0.0, 0.5)
            ins.set_title("zoom: 0-0.5 s", fontsize=7)
            ins.tick_params(labelsize=6)
        axes[0, c].set_title(name)
        axes[-1, c].set_xlabel("time [s]")
    figs = "4 and 5" if case == "nominal" else "7 and 8"
    fig.suptitle(f"Control signals, {case} case (cf. the paper's Figs. {figs})")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def plot_bhat(r: Rollout, case: str, path: Path, rho: float) -> None:
    """Fig. 9: ASTSMC's estimate b_hat [1/s] against time, with the true b and b (1 + rho)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(r.time, r.internals["b_hat"][0, :, j], color=COLORS["ASTSMC"], lw=1.2, label="b_hat (ASTSMC)")
        ax.axhline(r.b[0, j], color="k", ls="--", lw=1.0, label="true b")
        if rho:
            ax.axhline(r.b[0, j] * (1 + rho), color="gray", ls=":", lw=1.0, label=f"b (1 + rho), rho = {rho}")
        ax.set_ylabel(f"b_hat_{j + 1} [1/s]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"Adaptation of b_hat, {case} case (cf. the paper's Fig. 9)")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def reproduce(out: str | Path, dt: float = DT, u_max: float = U_MAX, figures: bool = True) -> dict[str, Any]:
    """Run everything, write the JSON (and figures) into ``out``, return the JSON content."""
    out = Path(out)
    runs = run_all(dt, u_max)
    res = results_json(runs, dt, u_max)
    if figures:
        import matplotlib

        matplotlib.use("Agg")
        for case, by_ctrl in runs.items():
            plot_tracking(by_ctrl, case, out / f"tracking_{case}.png")
            plot_control(by_ctrl, case, out / f"control_{case}.png")
        rho = float(get_scenario(CASES["perturbed"]).rho.low[0])
        plot_bhat(runs["perturbed"]["ASTSMC"], "perturbed", out / "bhat_perturbed.png", rho)
    write_json_atomic(out / "reproduction.json", res)
    return res


MARKDOWN_START, MARKDOWN_END = "<!-- reproduction:start -->", "<!-- reproduction:end -->"
#: the page that shows the reproduction (its block is rewritten by ``--markdown``)
MARKDOWN_PAGE = "docs/reproduction.md"


def markdown_block(res: dict[str, Any]) -> str:
    """The reproduction block of :data:`MARKDOWN_PAGE`: the command and the table it printed."""
    command = f"astsmc-reproduce --out docs/reproduction --markdown {MARKDOWN_PAGE}"
    return f"{MARKDOWN_START}\n```\n$ {command}\n{format_table(res)}\n```\n{MARKDOWN_END}"


def parser() -> Parser:
    """The command line of ``astsmc-reproduce``."""
    p = Parser(prog="astsmc-reproduce", description="Reproduce the paper's Tables 2-3 and Figs. 3-9.")
    p.add_argument("--out", default="out/reproduction", help="output folder (default: out/reproduction)")
    p.add_argument("--dt", type=float, default=DT, help="control period [s] (default 0.001)")
    p.add_argument("--u-max", type=float, default=U_MAX, help="actuator saturation [V] (default 10)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--markdown", help=f"also rewrite the reproduction block of this page (e.g. {MARKDOWN_PAGE})")
    return p


def _main(args: Any) -> int:
    t0 = time.perf_counter()
    check_out_dir(args.out)
    if args.markdown:  # fail before the runs when the page has no block
        read_block(args.markdown, MARKDOWN_START, MARKDOWN_END)
    res = reproduce(args.out, dt=args.dt, u_max=args.u_max, figures=not args.no_figures)
    print(format_table(res))
    if args.markdown:
        replace_block(args.markdown, MARKDOWN_START, MARKDOWN_END, markdown_block(res))
    print(f"wrote {Path(args.out) / 'reproduction.json'} and figures in {time.perf_counter() - t0:.1f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Command line: ``astsmc-reproduce --out DIR``; returns the exit status (:mod:`astsmc_eval.cli`)."""
    return run("astsmc-reproduce", parser(), _main, argv)


if __name__ == "__main__":
    raise SystemExit(main())

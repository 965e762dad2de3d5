"""How accurate each knowledge-based process is through a collision, against its number of elements.

Issue 10's knowledge figure: the quantitative and qualitative processes predict a collision
from the outcome stored in the element their search matches, so their accuracy depends on how
many elements they have. Both are scored on collisions observed with another knowledge seed
(held out), as the mean relative error of the predicted outgoing velocity. Writes
docs/knowledge-size.png and prints the table:

    python examples/knowledge_size.py [--out docs/knowledge-size.png]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path


from delibctl.config import DEFAULT
from delibctl.deliberation.knowledge import acquire, mean_relative_error
from delibctl.deliberation.qualitative import QualitativeProcess
from delibctl.deliberation.quantitative import QuantitativeProcess

SIZES = (10, 25, 50, 100, 200, 300, 600, 1000, 2000)
HELD_OUT_SEED = 999  # not the robot's knowledge seed (12345): collisions it has never seen
HELD_OUT = 500


def errors() -> dict[str, list[float]]:
    w, procs, know = DEFAULT.world, DEFAULT.processes, DEFAULT.knowledge
    big = dataclasses.replace(procs, quantitative_elements=max(SIZES), qualitative_elements=max(SIZES))
    kb = acquire(w, big, know)
    held = acquire(w, dataclasses.replace(procs, quantitative_elements=HELD_OUT, qualitative_elements=1),
                   dataclasses.replace(know, seed=HELD_OUT_SEED))
    out: dict[str, list[float]] = {"quantitative": [], "qualitative": []}
    for size in SIZES:
        sized = dataclasses.replace(kb, qualitative_elements=size, quantitative_elements=size)
        cfg = dataclasses.replace(procs, quantitative_elements=size, qualitative_elements=size)
        for name, cls in (("quantitative", QuantitativeProcess), ("qualitative", QualitativeProcess)):
            out[name].append(mean_relative_error(cls(w, cfg, sized).respond, held.cases))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/knowledge-size.png"))
    args = parser.parse_args()
    table = errors()
    print(f"{'elements':>9} {'quantitative':>13} {'qualitative':>12}")
    for i, size in enumerate(SIZES):
        print(f"{size:>9} {table['quantitative'][i]:>13.3f} {table['qualitative'][i]:>12.3f}")

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.0), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for name, marker in (("quantitative", "o"), ("qualitative", "s")):
        ax.plot(SIZES, table[name], marker=marker, label=name)
    for name, size in (("quantitative", DEFAULT.processes.quantitative_elements),
                       ("qualitative", DEFAULT.processes.qualitative_elements)):
        ax.axvline(size, color="grey", lw=0.8, ls=":")
        ax.annotate(f"{name}\ndefault ({size})", (size, 0.0), xytext=(3, 4),
                    textcoords="offset points", fontsize=7, color="grey", va="bottom")
    ax.set_xscale("log")
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("knowledge elements (log scale)")
    ax.set_ylabel("mean relative velocity error\nthrough a held-out collision")
    ax.set_title("Approximate knowledge: accuracy against the number of elements", fontsize=10)
    ax.legend(loc="upper right")
    fig.subplots_adjust(left=0.15, right=0.97, bottom=0.13, top=0.91)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

"""The minimal pydrake reproduction behind pfs_drake/campaign/memory.py.

    python analysis/pydrake_leak.py [--loops 20]

Builds and drops, `--loops` times each, a Python LeafSystem holding a 2 MB
array (np.ones, so its pages are resident) in five ways, and prints per way
how many of the dropped systems are still alive after `gc.collect()`
(weak references) and the growth of this process's VmRSS:

* `alone_plain`: the system only, no port: freed;
* `alone_callback`: the system alone, with an output port whose callback is
  one of its bound methods (drake issue 22515);
* `builder`: a plain system added to a DiagramBuilder, then dropped
  (drake issue 23161);
* `diagram`: the same, built into a diagram and simulated;
* `released`: as `diagram`, then `release_systems` on the diagram.

Measured on drake 1.51.1 (20 loops): alone_plain 0/20 alive, +2 MB;
alone_callback 20/20 alive, +37 MB; builder 20/20, +39 MB; diagram 20/20,
+40 MB (the arrays); released 0/20 alive, +2 MB: emptying the attributes
also drops the references that tie such a system to its builder, and it is
freed (a system whose callbacks are its own bound methods stays, empty).
"""

from __future__ import annotations

import argparse
import gc
import sys
import weakref

import numpy as np


def run(way: str, loops: int) -> tuple[int, float]:
    """(systems still alive, VmRSS growth [MB]) after `loops` of `way`."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder, LeafSystem

    from pfs_drake.campaign.memory import release_systems, resident_mb

    class Plain(LeafSystem):
        def __init__(self):
            super().__init__()
            self.big = np.ones(250_000)  # 2 MB, resident

    class Callback(Plain):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("y", 1, self.CalcY)

        def CalcY(self, context, output):
            output.SetAtIndex(0, 0.0)

    refs = []
    gc.collect()
    start = resident_mb()
    for _ in range(loops):
        system = Callback() if way == "alone_callback" else Plain()
        refs.append(weakref.ref(system))
        if way not in ("alone_plain", "alone_callback"):
            builder = DiagramBuilder()
            builder.AddSystem(system)
            if way in ("diagram", "released"):
                diagram = builder.Build()
                simulator = Simulator(diagram)
                simulator.AdvanceTo(0.1)
                del simulator
                if way == "released":
                    release_systems(diagram)
                del diagram
            del builder
        del system
        gc.collect()
    return sum(r() is not None for r in refs), resident_mb() - start


WAYS = ("alone_plain", "alone_callback", "builder", "diagram", "released")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--loops", type=int, default=20)
    args = parser.parse_args(argv)
    if args.loops < 1:
        parser.error(f"--loops must be >= 1, got {args.loops}")
    for way in WAYS:
        alive, growth = run(way, args.loops)
        print(f"{way:15s} {alive}/{args.loops} alive, VmRSS {growth:+.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``lavp-bench import``: convert external benchmark files into ``lavp-instance/1`` sets.

``import tsppd FILE|DIR ... --out DIR [--semantics classic|closure] [--strict]`` reads TSPPD files
(tsppdlib: TSPLIB ``.tsp`` with a ``PRECEDENCE_SECTION``, any supported edge weight type, or its
``.json`` form) into cost-matrix instances, one ``NAME.json`` per file
(:func:`lavp_bench.sets.tsppd.import_tsppd`). A bad file is one error line naming it and the rest
still import; the command then exits 2. ``--strict`` stops at the first bad file, before anything
is written.

``import pdtsp FILE|DIR ... --out DIR [--semantics classic|closure] [--strict]`` reads the
literature's PDTSP text files (Dumitrescu ``.txt``, RBO00 / PDP-X ``.pdt``; folders recursively)
with the ``.sol`` beside each as its best-known solution (:func:`lavp_bench.sets.pdtsp.import_pdtsp`).
"""

from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("import", help="convert external benchmark files into instance sets",
                       description="Convert external benchmark files into lavp-instance/1 files.")
    kinds = p.add_subparsers(dest="kind", required=True, metavar="KIND")
    t = kinds.add_parser("tsppd", help="TSPPD files (TSPLIB .tsp with PRECEDENCE_SECTION, or tsppdlib .json) -> "
                                       "cost-matrix instances",
                         description="Each file (or every *.tsp / *.json in a folder) becomes OUT/NAME.json: +0 is "
                                     "the start, -0 the car park, (+i, -i) user i; costs are the file's weights as "
                                     "TSPLIB defines them (EXPLICIT in every format, EUC_2D, CEIL_2D, ATT, GEO). "
                                     "Solvers that need a grid record such instances as skipped.")
    t.add_argument("paths", nargs="+", metavar="FILE|DIR", help="TSPPD files or folders of *.tsp / *.json files")
    t.add_argument("--out", required=True, metavar="DIR", help="folder for the instance files (created if missing)")
    t.add_argument("--semantics", choices=("classic", "closure"), default="classic",
                   help="classic (default; the literature's TSPPD): each node once along direct arcs; closure: a "
                        "route may pass through other nodes (arcs out of -0 then get a prohibitive cost)")
    t.add_argument("--strict", action="store_true", help="stop at the first bad file, writing nothing")
    t.set_defaults(func=main_tsppd)
    d = kinds.add_parser("pdtsp", help="the literature's PDTSP sets (Dumitrescu .txt, RBO00 / PDP-X .pdt) with their "
                                       "best-known .sol -> cost-matrix instances",
                         description="Each file (or every *.txt / *.pdt under a folder) becomes OUT/NAME.json: the "
                                     "depot is IS and CP, each request a user, costs nint Euclidean (int(d + 0.5)). "
                                     "The .sol beside a file becomes the instance's best_known solution once its "
                                     "tour replays to its cost through the route check.")
    d.add_argument("paths", nargs="+", metavar="FILE|DIR", help="PDTSP files or folders (searched recursively)")
    d.add_argument("--out", required=True, metavar="DIR", help="folder for the instance files (created if missing)")
    d.add_argument("--semantics", choices=("classic", "closure"), default="classic",
                   help="classic (default; the literature's PDTSP): each node once along direct arcs; closure: a "
                        "route may pass through other locations")
    d.add_argument("--strict", action="store_true", help="stop at the first bad file, writing nothing")
    d.set_defaults(func=main_pdtsp)


def main_tsppd(args) -> int:
    from lavp_bench.sets.tsppd import import_tsppd

    return _report(import_tsppd(args.paths, args.out, semantics=args.semantics, strict=args.strict), args.out)


def main_pdtsp(args) -> int:
    from lavp_bench.sets.pdtsp import import_pdtsp

    return _report(import_pdtsp(args.paths, args.out, semantics=args.semantics, strict=args.strict), args.out)


def _report(result, out: str) -> int:
    import sys

    from lavp_bench.model.outputs import printable

    for e in result.failed:
        print(f"lavp-bench: error: {printable(e)}", file=sys.stderr)
    n = len(result.written)
    print(f"wrote {n} instance{'s' if n != 1 else ''} to {out}"
          + (f"; {len(result.failed)} file{'s' if len(result.failed) != 1 else ''} failed" if result.failed else ""))
    return 2 if result.failed else 0

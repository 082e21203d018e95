"""``mixed-coord scenario show|list|fields``."""

from __future__ import annotations

from ..core.resources import builtin_scenarios
from ..core.scenario import load_scenario


def add_arguments(p) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION")
    sub.required = True
    show = sub.add_parser("show", help="print a scenario, every field explicit, as YAML that 'run' accepts")
    show.add_argument("name", nargs="?", default="paper", help="built-in name or file (default: paper)")
    sub.add_parser("list", help="list the built-in scenarios")
    sub.add_parser("fields", help="print the table of every scenario field (docs/scenario-fields.md)")


def run(args) -> int:
    if args.action == "list":
        for name, path in builtin_scenarios().items():
            print(f"{name}\t{path}")
        return 0
    if args.action == "fields":
        from ..core.fields import field_table

        print(field_table(), end="")
        return 0
    sc = load_scenario(args.name)
    print(f"# mixed_coord scenario {sc.name!r}, every field explicit (mixed-coord scenario show {args.name})")
    print(sc.to_yaml(), end="")
    return 0

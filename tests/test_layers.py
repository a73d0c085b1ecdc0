"""The layering of docs/architecture.md holds: the import-linter contracts in pyproject.toml are kept,
no module imports another that imports it back, and no file outside ``dcomm/tasks/`` (and the
benchmarks) compares a task's name."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_import_contracts_are_kept(monkeypatch, capsys):
    from importlinter.cli import lint_imports

    monkeypatch.chdir(ROOT)
    assert lint_imports() == 0, capsys.readouterr().out[-3000:]


def _cycles(imports: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for root in sorted(imports):
        if root in index:
            continue
        work = [(root, iter(sorted(imports[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on.add(child)
                    work.append((child, iter(sorted(imports.get(child, ())))))
                elif child in on:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                comp = []
                while True:
                    m = stack.pop()
                    on.discard(m)
                    comp.append(m)
                    if m == node:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_no_import_cycles():
    """A package's ``__init__`` re-exporting its own modules is not a cycle; anything else is."""
    import grimp

    graph = grimp.build_graph("dcomm", exclude_type_checking_imports=True, cache_dir=None)

    def related(a: str, b: str) -> bool:
        return a.startswith(b + ".") or b.startswith(a + ".")

    imports = {m: {i for i in graph.find_modules_directly_imported_by(m) if not related(m, i)} for m in graph.modules}
    assert _cycles(imports) == []


def test_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_task_name_is_compared_outside_the_tasks():
    names = "|".join(("cora", "gridnav", "vmas", "relay"))
    compare = re.compile(rf"""(==|!=|\bin)\s*\(?["']({names})["']|["']({names})["']\s*(==|!=)""")
    hits = [f"{p.relative_to(ROOT)}:{n}: {line.strip()}"
            for p in (ROOT / "dcomm").rglob("*.py") if not p.is_relative_to(ROOT / "dcomm" / "tasks")
            and not p.is_relative_to(ROOT / "dcomm" / "bench")
            for n, line in enumerate(p.read_text().splitlines(), 1) if compare.search(line)]
    assert hits == []

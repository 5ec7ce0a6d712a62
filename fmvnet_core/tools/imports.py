"""Which project module imports which, read from the source (``ast``, nothing is imported).

    python -m fmvnet_core.tools.imports             # every module and what it imports
    python -m fmvnet_core.tools.imports --layers    # only the imports between commands/benchmarks
    python -m fmvnet_core.tools.imports --longest 15  # the longest functions

Function-local imports count like top-level ones. A *command* is a module under
``fmvnet_core.commands`` or ``fmvnet_ros.commands``; a *benchmark* is one under
``fmvnet_core.benchmarks`` or ``fmvnet_ros.benchmarks``. The layering rule (checked by
``test/test_layering.py``): no command or benchmark imports a command.
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

PACKAGES = ("fmvnet_core", "fmvnet_ros")
ROOT = Path(__file__).resolve().parents[2]
COMMAND_PREFIXES = ("fmvnet_core.commands.", "fmvnet_ros.commands.")
BENCHMARK_PREFIXES = ("fmvnet_core.benchmarks.", "fmvnet_ros.benchmarks.")


def module_files(root: Path = ROOT) -> dict[str, Path]:
    """Dotted module name -> source file, for every module of the two packages."""
    files = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            files[".".join(parts)] = path
    return files


def imports_of(module: str, path: Path, known: set[str]) -> set[str]:
    """The project modules that ``module`` imports anywhere in its source."""
    found: set[str] = set()
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            names = [f"{base}.{alias.name}" for alias in node.names] + [base]
        else:
            continue
        for name in names:
            while name and name not in known:  # `from pkg import function` -> pkg
                name = name.rpartition(".")[0]
            if name and name != module:
                found.add(name)
    return found


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    files = module_files(root)
    return {module: imports_of(module, path, set(files)) for module, path in files.items()}


def is_command(module: str) -> bool:
    return module.startswith(COMMAND_PREFIXES)


def is_benchmark(module: str) -> bool:
    return module.startswith(BENCHMARK_PREFIXES)


def layering_violations(graph: dict[str, set[str]]) -> list[str]:
    """``A -> B`` for every command or benchmark A that imports a command B, and for every
    fmvnet_core module that imports fmvnet_ros."""
    bad = []
    for module, targets in sorted(graph.items()):
        for target in sorted(targets):
            if (is_command(module) or is_benchmark(module)) and is_command(target):
                bad.append(f"{module} -> {target}")
            elif module.startswith("fmvnet_core") and target.startswith("fmvnet_ros"):
                bad.append(f"{module} -> {target}")
    return bad


def longest_functions(root: Path = ROOT, count: int = 15) -> list[tuple[int, str]]:
    """(lines, module:qualified name) of the ``count`` longest functions and methods."""
    found = []
    for module, path in module_files(root).items():
        if module.startswith("fmvnet_core.tools"):
            continue

        def visit(node: ast.AST, prefix: str) -> None:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    name = f"{prefix}{child.name}"
                    found.append(((child.end_lineno or child.lineno) - child.lineno + 1, f"{module}:{name}"))
                    visit(child, name + ".")
                elif isinstance(child, ast.ClassDef):
                    visit(child, f"{prefix}{child.name}.")

        visit(ast.parse(path.read_text(), str(path)), "")
    return sorted(found, key=lambda item: (-item[0], item[1]))[:count]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layers", action="store_true", help="only imports from or of commands and benchmarks")
    parser.add_argument("--longest", type=int, metavar="N", help="print the N longest functions instead")
    args = parser.parse_args(argv)
    if args.longest:
        for lines, name in longest_functions(count=args.longest):
            print(f"{lines:5d}  {name}")
        return 0
    graph = import_graph()
    for module, targets in sorted(graph.items()):
        if args.layers:
            targets = {t for t in targets if is_command(t) or ((is_command(module) or is_benchmark(module)) and
                                                               (is_benchmark(t) or t.startswith("fmvnet_ros")))}
        if targets:
            print(f"{module} -> {', '.join(sorted(targets))}")
    violations = layering_violations(graph)
    print(f"\nlayering violations ({len(violations)}): command/benchmark -> command, fmvnet_core -> fmvnet_ros")
    for line in violations:
        print(f"  {line}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The kernel cache is keyed by the sources a kernel is built from: an edit is never answered
with old machine code, and a user's NUMBA_CACHE_DIR is where the cache goes."""

import json
import math
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from omniloc import _cache

PACKAGE = Path(_cache.PACKAGE_DIR)

# Runs the wheel drive (motors._advance, whose step ends in geometry.arc.arc_step: a callee in
# another package) and prints the final state and how many kernels this process compiled.
PROBE = textwrap.dedent("""
    import json, numpy as np
    from omniloc import _compile
    from omniloc.control.motors import Drive
    drive = Drive(pose=(0.0, 0.0, 0.0), dt=1e-3, max_steps=200)
    drive.run(np.array([4.0, -2.0, 1.0]), 150)
    print(json.dumps({"state": drive.state.tolist(), "compiles": _compile.compiles(),
                      "file": __import__("omniloc").__file__}))
""")


def _copy_package(tmp_path) -> Path:
    root = tmp_path / "pkg"
    shutil.copytree(PACKAGE, root / "omniloc", ignore=shutil.ignore_patterns("__pycache__"))
    return root


def _probe(root: Path, cache_dir: Path | None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(root)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(cache_dir)
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=600,
                         cwd=root)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout.strip().splitlines()[-1])
    assert Path(data["file"]).resolve() == (root / "omniloc" / "__init__.py").resolve()
    return data


def test_editing_a_callee_in_another_module_recompiles_its_caller(tmp_path):
    root = _copy_package(tmp_path)
    cache = tmp_path / "cache"
    first = _probe(root, cache)
    assert first["compiles"] > 0
    again = _probe(root, cache)
    assert again["compiles"] == 0 and again["state"] == first["state"]  # loaded from the cache
    arc = root / "omniloc" / "geometry" / "arc.py"
    text = arc.read_text()
    head = "def arc_step(x, y, th, dx, dy, dth):\n"
    assert text.count(head) == 1
    arc.write_text(text.replace(head, head + "    dx = 2.0 * dx\n"))  # the callee moves the robot twice as far forward
    edited = _probe(root, cache)
    assert edited["compiles"] > 0
    assert edited["state"][:3] != first["state"][:3]  # the new callee's result, not the cached one
    assert edited["state"][3:] == first["state"][3:]  # the wheel speeds do not go through arc_step


def test_a_users_numba_cache_dir_holds_the_cache_and_the_default_is_in_the_package(tmp_path):
    root = _copy_package(tmp_path)
    cache = tmp_path / "user cache"
    _probe(root, cache)
    tag = [p.name for p in cache.iterdir()]
    assert len(tag) == 1 and tag[0].startswith("omniloc-")
    names = {p.name.rsplit("-", 1)[0] for p in (cache / tag[0]).iterdir()}
    assert {"omniloc.control.motors", "omniloc.geometry.arc"} <= names  # the drive and its callee
    assert not (root / "omniloc" / "__pycache__" / "numba").exists()
    _probe(root, None)
    assert any((root / "omniloc" / "__pycache__" / "numba").rglob("*.nbi"))


def test_the_key_covers_the_import_closure():
    passes = _cache.closure("omniloc.vision._passes")
    assert {"omniloc.vision._labels", "omniloc.vision.grouping", "omniloc._jit"} <= set(passes)
    assert "omniloc.render._kernels" not in passes
    assert not set(passes) & _cache.OUTSIDE_KERNELS  # bookkeeping, not kernel code
    assert "omniloc.control.odometry" in _cache.closure("omniloc.control.motors")
    assert len(_cache.source_key("omniloc.control.motors")) == 64
    assert _cache.module_cache_dir("omniloc.control.motors").startswith(_cache.cache_root())


def test_imports_of_reads_every_import_form(tmp_path, monkeypatch):
    pkg = tmp_path / "omniloc"
    (pkg / "sub").mkdir(parents=True)
    for name in ("__init__.py", "a.py", "b.py", "c.py", "sub/__init__.py", "sub/d.py", "sub/e.py"):
        (pkg / name).write_text("")
    (pkg / "sub" / "d.py").write_text(textwrap.dedent("""
        from . import e
        from ..a import thing
        from .. import (
            b,  # a module, named in parentheses
            not_a_module,
        )
        def f():
            import omniloc.c
    """))
    monkeypatch.setattr(_cache, "PACKAGE_DIR", str(pkg))
    _cache.imports_of.cache_clear()
    try:
        found = _cache.imports_of("omniloc.sub.d")
    finally:
        _cache.imports_of.cache_clear()
    assert found == {"omniloc.sub", "omniloc.sub.e", "omniloc.a", "omniloc", "omniloc.b", "omniloc.c"}


def test_stale_directories_are_found_and_pruned(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    import numba.core.config

    monkeypatch.setattr(numba.core.config, "CACHE_DIR", str(tmp_path))
    root = Path(_cache.cache_root())
    current = Path(_cache.module_cache_dir("omniloc.control.motors"))
    old = root / ("omniloc.control.motors-" + "0" * 20)
    gone = root / ("omniloc.control.no_such_module-" + "1" * 20)
    for p in (current, old, gone):
        p.mkdir(parents=True)
    assert _cache.stale_dirs() == sorted([str(old), str(gone)])
    assert _cache.prune() == 2
    assert current.exists() and not old.exists() and not gone.exists()


def test_a_kernel_that_cannot_be_cached_runs_with_numba_s_warning(tmp_path, monkeypatch):
    import ctypes
    import ctypes.util
    import warnings

    import numba.core.config
    from numba.core.errors import NumbaWarning

    from omniloc._jit import njit

    monkeypatch.setattr(numba.core.config, "CACHE_DIR", str(tmp_path))
    libm = ctypes.CDLL(ctypes.util.find_library("m") or None)
    cos = libm.cos
    cos.restype, cos.argtypes = ctypes.c_double, [ctypes.c_double]
    # a kernel of an omniloc module (so it gets the keyed cache) that calls a ctypes function:
    # its machine code holds the function's address, which numba never caches
    scope = {"__name__": "omniloc.control.motors", "cos": cos}
    exec("def twice_cos(x):\n    return 2.0 * cos(x)\n", scope)
    kernel = njit(scope["twice_cos"])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert kernel(0.0) == 2.0
    assert any(issubclass(w.category, NumbaWarning) and "dynamic globals" in str(w.message) for w in caught)


# A kernel loaded from the cache, then linked into a kernel this process compiles (numba parses
# the cached kernel's linking bitcode only then: omniloc._cache.KeyedCacheImpl).
LINK_PROBE = textwrap.dedent("""
    import json, math, sys
    import numba
    from omniloc import _compile
    from omniloc.geometry import arc
    if sys.argv[1] == "save":
        value = arc.wrap_angle_kernel(7.0)
    else:
        @numba.njit(cache=False)
        def caller(x):
            return 2.0 * arc.wrap_angle_kernel(x)
        value = caller(7.0) / 2.0
    library = next(iter(arc.wrap_angle_kernel.overloads.values())).library
    print(json.dumps({"value": value, "hits": sum(arc.wrap_angle_kernel.stats.cache_hits.values()),
                      "library": type(library).__name__, "compiles": _compile.compiles()}))
""")


def _run_probe(probe: str, arg: str, cache_dir) -> dict:
    """Run ``probe`` (a script printing one JSON line) with ``arg`` in a fresh process whose numba cache
    is ``cache_dir``; its JSON."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir), PYTHONPATH=str(PACKAGE.parent))
    out = subprocess.run([sys.executable, "-c", probe, arg], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_a_cached_kernel_loads_without_its_linking_bitcode_and_still_links_into_new_kernels(tmp_path):
    saved = _run_probe(LINK_PROBE, "save", tmp_path)
    assert saved["hits"] == 0 and saved["compiles"] == 1
    linked = _run_probe(LINK_PROBE, "link", tmp_path)  # the callee from the cache, the caller compiled here and linked against it
    assert linked["hits"] == 1 and linked["library"] == "LazyLinkingLibrary" and linked["compiles"] == 1
    assert linked["value"] == saved["value"] == math.remainder(7.0, 2 * math.pi)


@pytest.mark.parametrize("how", ["another numba release", "numba internals the loader does not know"])
def test_a_cached_kernel_loads_numbas_own_way_when_the_lazy_loader_does_not_fit(tmp_path, how):
    _run_probe(LINK_PROBE, "save", tmp_path)
    if how == "another numba release":
        patch = "_cache.LAZY_NUMBA = (0, 1)\n"
    else:  # the lazy loader fails inside: the kernel still loads, numba's own way
        patch = ("from numba.core.codegen import JITCodeLibrary\n"
                 "def broken(*args, **kwargs):\n    raise AttributeError('moved')\n"
                 "_cache._lazy_library_classes = lambda: (JITCodeLibrary, broken)\n")
    probe = "from omniloc import _cache\n" + patch + LINK_PROBE.replace("if sys.argv[1] == \"save\":", "if False:")
    loaded = _run_probe(probe, "link", tmp_path)
    assert loaded["hits"] == 1 and loaded["library"] != "LazyLinkingLibrary"
    assert loaded["value"] == math.remainder(7.0, 2 * math.pi)


def test_a_cached_kernel_has_the_symbols_numba_would_register():
    from numba.core.codegen import JitEngine

    from omniloc.geometry import arc

    arc.wrap_angle_kernel(1.0)  # compiled or loaded by this process
    overload = next(iter(arc.wrap_angle_kernel.overloads.values()))
    module = overload.library._get_module_for_linking()
    probe = JitEngine.__new__(JitEngine)
    probe._defined_symbols = set()
    JitEngine._load_defined_symbols(probe, module)  # what numba itself registers for the module
    assert probe._defined_symbols == set(_cache._defined_symbols(module))
    assert overload.fndesc.mangled_name in probe._defined_symbols  # the kernel itself is among them


# numba's runtime (NRT) in a process that loads a cached kernel, then compiles one that allocates
# (so links against the runtime and calls it); ``made`` counts the runtime's builds from LLVM IR.
RUNTIME_PROBE = textwrap.dedent("""
    import json, sys
    import numpy as np
    import numba
    from numba.core.runtime import nrtdynmod
    from omniloc import _cache
    made = []
    create = nrtdynmod.create_nrt_module
    def counted(ctx):
        made.append(1)
        return create(ctx)
    nrtdynmod.create_nrt_module = counted
    exec(sys.argv[1])  # the case's change, if any
    from omniloc.geometry import arc
    first = arc.wrap_angle_kernel(7.0)
    @numba.njit(cache=False)
    def halves(n):
        out = np.empty(n)
        for i in range(n):
            out[i] = arc.wrap_angle_kernel(7.0 * i)
        return out[: n // 2].copy()
    print(json.dumps({"made": len(made), "values": halves(9).tolist() + [first]}))
""")


def test_numbas_runtime_is_built_once_then_read_from_the_cache(tmp_path):
    def run(change=""):
        return _run_probe(RUNTIME_PROBE, change, tmp_path)

    built = run()
    assert built["made"] == 1
    [saved] = list(tmp_path.glob("omniloc-*/nrt-*.pickle"))
    read = run()
    assert read["made"] == 0 and read["values"] == built["values"]  # the runtime's machine code from the file
    saved.write_bytes(b"not a pickle")
    mended = run()  # an unreadable file: the runtime is built again and the file written anew
    assert mended["made"] == 1 and mended["values"] == built["values"]
    assert run()["made"] == 0
    other = run("_cache.LAZY_NUMBA = (0, 1)")  # another numba release: numba sets its runtime up itself
    assert other["made"] == 1 and other["values"] == built["values"]
    broken = run("_cache._read_runtime = lambda path: ('nrt', 'object', (b'', b''))")  # steps that do not fit
    assert broken["made"] == 1 and broken["values"] == built["values"]


# A cached kernel that links numba's own array code (``a[:n].copy()``): loading it should import
# none of numba's lowering modules, and a kernel compiled afterwards links the same code.
ENV_PROBE = textwrap.dedent("""
    import json, sys
    import numpy as np
    from omniloc.geometry import numeric
    value = numeric.median(np.array([3.0, 1.0, 2.0, 5.0]), 4)
    imported = sorted(m for m in ("numba.np.arrayobj", "numba.np.npyimpl") if m in sys.modules)
    if sys.argv[1] == "compile after":
        import numba
        @numba.njit(cache=False)
        def both(a):
            return a[:2].copy().sum() + numeric.median(a, 3)
        value = [value, both(np.array([3.0, 1.0, 2.0]))]
    print(json.dumps({"value": value, "hits": sum(numeric.median.stats.cache_hits.values()),
                      "imported": imported}))
""")


def test_a_cached_kernel_loads_without_importing_numbas_lowering_modules(tmp_path):
    saved = _run_probe(ENV_PROBE, "save", tmp_path)
    assert saved["hits"] == 0 and saved["value"] == 2.5
    loaded = _run_probe(ENV_PROBE, "load", tmp_path)
    assert loaded["hits"] == 1 and loaded["value"] == 2.5 and loaded["imported"] == []
    after = _run_probe(ENV_PROBE, "compile after", tmp_path)  # numba's array code compiled into a new kernel beside the loaded one
    assert after["hits"] == 1 and after["value"] == [2.5, 4.0 + 2.0]

"""Where omniloc's compiled kernels are cached, under a key of the sources they are built from.

numba's own cache checks only the file that defines a kernel, so an edit to a
helper in another module (a callee inlined into the kernel, or a constant
frozen into it) would leave the old machine code in use. Here every module
that defines kernels gets a *source key*: a hash of its own source and of every
omniloc module it imports, transitively. The key names the cache directory and
is the stamp numba's index is checked against, so an edit anywhere in a
kernel's import closure sends the next run to a fresh, empty directory.

The cache root is, in order: ``$NUMBA_CACHE_DIR`` (numba's own setting,
honoured), else ``__pycache__/numba`` inside the installed package when it is
writable, else the user's cache directory (``~/.cache/omniloc`` on Linux).
Below the root, ``omniloc-<hash of the package path>/`` keeps two installed
copies apart, and each kernel module has ``<module>-<source key>/``.

Nothing is read at import: the keys are computed when a kernel first looks in
its cache (:class:`KeyedFunctionCache` is lazy).
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import re
import shutil
import sys
import tempfile

PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
#: Modules every kernel module imports (through ``omniloc._jit``) that hold no code or constant
#: a kernel is built from: the cache and compile-time bookkeeping. They stay out of the keys.
OUTSIDE_KERNELS = frozenset({"omniloc._cache", "omniloc._compile"})
_IMPORT = re.compile(r"^[ \t]*(?:from[ \t]+(\.+[\w.]*|omniloc[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n#]*)"
                     r"|import[ \t]+(omniloc[\w.]*))", re.M)


def _module_file(name: str) -> str | None:
    """The source file of module ``name`` (dotted, inside omniloc) or None."""
    parts = name.split(".")
    if parts[0] != "omniloc":
        return None
    base = os.path.join(PACKAGE_DIR, *parts[1:])
    for path in (base + ".py", os.path.join(base, "__init__.py")):
        if os.path.isfile(path):
            return path
    return None


def _resolve(module: str, is_package: bool, dots: str, rest: str) -> str:
    """The absolute module name of ``from <dots><rest> import`` written in ``module``."""
    if not dots:
        return rest
    base = module.split(".")
    base = base if is_package else base[:-1]
    base = base[: len(base) - (len(dots) - 1)]
    return ".".join(base + ([rest] if rest else []))


@functools.lru_cache(maxsize=None)
def imports_of(module: str) -> frozenset[str]:
    """The omniloc modules that ``module``'s source imports (any import statement, at any depth)."""
    path = _module_file(module)
    if path is None:
        return set()
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    is_package = path.endswith("__init__.py")
    found = set()
    for source, names, plain in _IMPORT.findall(text):
        if plain:
            found.add(plain)
            continue
        dots = source[: len(source) - len(source.lstrip("."))]
        target = _resolve(module, is_package, dots, source[len(dots):])
        found.add(target)
        names = re.sub(r"#[^\n]*", "", names)
        for name in re.findall(r"[A-Za-z_]\w*", names):
            if _module_file(f"{target}.{name}") is not None:  # ``from . import _kernels``: a module
                found.add(f"{target}.{name}")
    # a module's parent packages run first on import
    return frozenset(m for m in found if _module_file(m) is not None)


def closure(module: str) -> tuple[str, ...]:
    """``module`` and every omniloc module it imports, transitively, sorted."""
    seen, todo = set(), [module]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo.extend(imports_of(m) - seen - OUTSIDE_KERNELS)
    return tuple(sorted(m for m in seen if _module_file(m) is not None))


@functools.lru_cache(maxsize=None)
def source_key(module: str) -> str:
    """Hex SHA-256 of the sources of :func:`closure` of ``module`` (names and bytes)."""
    digest = hashlib.sha256()
    for m in closure(module):
        with open(_module_file(m), "rb") as fh:
            data = fh.read()
        digest.update(m.encode() + b"\0" + len(data).to_bytes(8, "little") + data)
    return digest.hexdigest()


def _writable(path: str) -> bool:
    try:
        os.makedirs(path, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
        return True
    except OSError:
        return False


@functools.lru_cache(maxsize=None)
def _default_root() -> str:
    in_tree = os.path.join(PACKAGE_DIR, "__pycache__", "numba")
    if _writable(in_tree):
        return in_tree
    from numba.misc.appdirs import AppDirs

    return AppDirs(appname="omniloc", appauthor=False).user_cache_dir


def cache_root() -> str:
    """The directory under which omniloc's kernels of this installed copy are cached."""
    config = sys.modules.get("numba.core.config")  # numba's setting once imported, else its variable
    root = (config.CACHE_DIR if config is not None else os.environ.get("NUMBA_CACHE_DIR", "")) or _default_root()
    tag = hashlib.sha1(PACKAGE_DIR.encode()).hexdigest()[:12]
    return os.path.join(root, f"omniloc-{tag}")


def module_cache_dir(module: str) -> str:
    """The cache directory of the kernels of ``module`` (dotted name) at its current source key."""
    return os.path.join(cache_root(), f"{module}-{source_key(module)[:20]}")


def stale_dirs() -> list[str]:
    """Cache directories of this copy whose source key is no longer current (left by edits)."""
    root = cache_root()
    try:
        names = os.listdir(root)
    except OSError:
        return []
    out = []
    for name in names:
        module, _, key = name.rpartition("-")
        if module.startswith("omniloc.") and _module_file(module) is not None and len(key) == 20:
            if key != source_key(module)[:20]:
                out.append(os.path.join(root, name))
        elif module.startswith("omniloc."):  # a module that no longer exists
            out.append(os.path.join(root, name))
    return sorted(out)


def prune() -> int:
    """Delete :func:`stale_dirs`; returns how many were deleted."""
    gone = 0
    for path in stale_dirs():
        shutil.rmtree(path, ignore_errors=True)
        gone += 1
    return gone


#: Tag of the cached payloads written here (and part of the index stamp, so that a cache written
#: in another payload format is never read, only replaced).
PAYLOAD_FORMAT = "omniloc-lazy-linking-2"

#: The numba release (major, minor) whose ``JITCodeLibrary._unserialize`` the lazy loader below
#: follows step by step. With any other numba a cached kernel loads numba's own way, as it does
#: when the lazy loader meets numba internals it does not know.
LAZY_NUMBA = (0, 68)


@functools.lru_cache(maxsize=1)
def _lazy_loading_fits() -> bool:
    """Whether the installed numba is the release the lazy loader follows (:data:`LAZY_NUMBA`),
    decided once per process."""
    import numba

    return tuple(int(part) for part in numba.__version__.split(".")[:2] if part.isdigit()) == LAZY_NUMBA


def _lazy_library_classes():
    """numba's JIT code library with its linking bitcode parsed on first use, and the loader that makes one."""
    import llvmlite.binding as ll
    from numba.core.codegen import JITCodeLibrary

    class LazyLinkingLibrary(JITCodeLibrary):
        """A cached kernel's code library whose bitcode for linking into later compiles (numba's
        "shared module") is kept as bytes and parsed only when a compile in this process links it."""

        @property
        def _shared_module(self):
            module = self.__dict__.get("_omniloc_shared")
            if isinstance(module, bytes):
                module = self.__dict__["_omniloc_shared"] = ll.parse_bitcode(module)
            return module

        @_shared_module.setter
        def _shared_module(self, value):
            self.__dict__["_omniloc_shared"] = value

    def unserialize(codegen, state, defined):
        """numba's ``JITCodeLibrary._unserialize`` of an object-code library, with the linking
        bitcode left unparsed and its defined symbols (``defined``, listed when the kernel was
        saved) registered with the JIT engine as numba would after parsing it."""
        name, kind, (object_code, shared_bitcode) = state
        library = codegen.create_library(name)
        library.__dict__.pop("_shared_module", None)
        library.__class__ = LazyLinkingLibrary
        library.enable_object_caching()
        library._set_compiled_object(object_code)
        library._shared_module = shared_bitcode
        library._finalize_final_module()
        codegen._engine._defined_symbols |= defined
        return library

    return JITCodeLibrary, unserialize


def _runtime_file(codegen) -> str:
    """The file in :func:`cache_root` that holds numba's runtime (NRT) compiled for this
    numba, llvmlite, CPU and NRT debug setting."""
    import llvmlite
    import numba
    from numba.core import config

    what = (numba.__version__, llvmlite.__version__, codegen.magic_tuple(), config.DEBUG_NRT,
            config.DEBUG_NRT_STACK_LIMIT, config.MACHINE_BITS)
    return os.path.join(cache_root(), f"nrt-{hashlib.sha1(repr(what).encode()).hexdigest()[:16]}.pickle")


def _read_runtime(path: str):
    """The serialized runtime library in ``path`` (numba's ``(name, "object", (code, bitcode))``), or None."""
    try:
        with open(path, "rb") as fh:
            state = pickle.load(fh)
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError, ValueError, TypeError):
        return None
    ok = (isinstance(state, tuple) and len(state) == 3 and state[1] == "object" and isinstance(state[2], tuple)
          and len(state[2]) == 2 and all(isinstance(part, bytes) for part in state[2]))
    return state if ok else None


def _write_runtime(path: str, state) -> None:
    """Write ``state`` to ``path`` whole or not at all (another process may be writing it too)."""
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), prefix=".nrt-")
        with os.fdopen(fd, "wb") as fh:
            pickle.dump(state, fh, protocol=4)
        os.replace(tmp, path)
    except OSError:  # a read-only cache: the next process compiles the runtime again
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)


def _runtime_from_cache(rtsys, target_context) -> None:
    """numba's ``_Runtime.initialize``, with the runtime's machine code read from
    :func:`_runtime_file` when an earlier process wrote it there (and written there when not)."""
    from llvmlite import binding as ll
    from numba.core import config
    from numba.core.compiler_lock import global_compiler_lock
    from numba.core.runtime import _nrt_python, nrtdynmod

    with global_compiler_lock:
        if rtsys._init:
            return
        if config.NRT_STATS:
            _nrt_python.memsys_enable_stats()
        for name, address in _nrt_python.c_helpers.items():
            ll.add_symbol(name if name.startswith("_") else "NRT_" + name, address)
        codegen = target_context.codegen()
        path = _runtime_file(codegen)
        state = _read_runtime(path)
        if state is not None:
            library = codegen.unserialize_library(state)
        else:
            module, library = nrtdynmod.create_nrt_module(target_context)
            library.enable_object_caching()  # so that its machine code can be saved
            library.add_ir_module(module)
            library.finalize()
            _write_runtime(path, library.serialize_using_object_code())
        rtsys._library = library
        rtsys._init = True


def initialize_runtime(target_context) -> None:
    """Set up numba's runtime (NRT), which every kernel needs, once per process.

    numba builds the runtime's few functions (reference counts, atomics) from LLVM IR in every
    process, a large part of a warm command's kernel loading. On the numba release the cache
    follows (:data:`LAZY_NUMBA`) they are compiled once and their machine code is kept in the
    cache like a kernel's; on any other release, or when the steps followed do not fit the
    installed numba, numba sets the runtime up its own way.
    """
    from numba.core.runtime import rtsys

    if _lazy_loading_fits() and not rtsys._init:
        try:
            _runtime_from_cache(rtsys, target_context)
        except (AttributeError, TypeError, ValueError, RuntimeError):  # numba's internals are not the ones followed
            pass
    rtsys.initialize(target_context)  # numba's own (returns at once when the runtime is set up)



class _NumbaEnvironment:
    """Pickles as the environment of one of numba's own functions (an array allocation, a ufunc,
    ``min``) that a cached kernel links in, without importing numba's module of it on load.

    numba saves with a kernel the environment (module globals and constants for object code)
    of every function linked into it, and loading the kernel imports each one's module to
    rebuild it: for numba's array and ufunc code that is most of numba's lowering machinery,
    the largest part of a warm command's kernel loading. Code compiled in nopython mode never
    reads those globals, so an environment that holds no constants is rebuilt with its
    module's globals only when that module is already imported, else with just its name.
    """

    __slots__ = ("module", "name")

    def __init__(self, module: str, name: str):
        self.module, self.name = module, name

    def __reduce__(self):
        return _numba_environment, (self.module, self.name)


def _numba_environment(module: str, name: str):
    """The environment ``name`` of a function of numba's module ``module`` (see :class:`_NumbaEnvironment`)."""
    from numba.core.environment import Environment, lookup_environment

    env = lookup_environment(name)
    if env is None:
        loaded = sys.modules.get(module)
        env = Environment(loaded.__dict__ if loaded is not None else {"__name__": module})
        env.env_name = name
        Environment._memo[name] = env  # as numba's own rebuild does: one object per name
    return env


def _light_environments(envs) -> tuple:
    """``envs`` (a cached kernel's referenced environments) with numba's own constant-free ones
    as :class:`_NumbaEnvironment`."""
    out = []
    for env in envs:
        module = env.globals.get("__name__") if isinstance(env.globals, dict) else None
        plain = isinstance(module, str) and module.split(".")[0] == "numba" and not env.consts
        out.append(_NumbaEnvironment(module, env.env_name) if plain else env)
    return tuple(out)


def _defined_symbols(module) -> frozenset:
    """The names numba's JIT engine registers for a library's linking module (``_load_defined_symbols``)."""
    return frozenset(gv.name for values in (module.functions, module.global_variables) for gv in values
                     if not gv.is_declaration)


def _numba_classes():
    """omniloc's numba cache classes, defined on first use (they subclass numba's, imported here)."""
    return _function_cache_class(_cache_impl_class(_locator_class()))


def _locator_class():
    from numba.core.caching import _CacheLocator

    class KeyedLocator(_CacheLocator):
        """numba cache locator: :func:`module_cache_dir`, stamped with :func:`source_key`."""

        def __init__(self, py_func, py_file):
            self._py_file = py_file  # numba's warning about an uncachable kernel names it
            self._module = py_func.__module__
            self._lineno = py_func.__code__.co_firstlineno
            self._path = module_cache_dir(self._module)

        def get_cache_path(self):
            return self._path

        def get_source_stamp(self):
            return f"{source_key(self._module)} {PAYLOAD_FORMAT}"

        def get_disambiguator(self):
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            if _module_file(py_func.__module__) is None:
                return None
            self = cls(py_func, py_file)
            try:
                self.ensure_cache_path()
            except OSError:
                return None
            return self

    return KeyedLocator


def _cache_impl_class(locator):
    from numba.core import compiler
    from numba.core.caching import CompileResultCacheImpl

    jit_library, unserialize = _lazy_library_classes()
    lazy = _lazy_loading_fits()

    class KeyedCacheImpl(CompileResultCacheImpl):
        """numba's compile-result cache, saving with each kernel the symbols its library defines.

        A warm process then loads a kernel without parsing its linking bitcode and walking every
        function in it (what numba does to learn those symbols): about two fifths of the load. The
        bitcode is parsed when a compile links the kernel into another one, as numba would. The
        environments of numba's own functions linked into the kernel are saved as
        :class:`_NumbaEnvironment`, so loading imports none of numba's lowering modules.
        """

        _locator_classes = [locator]

        def reduce(self, cres):
            payload = cres._reduce()
            if lazy:  # the referenced environments come last (CompileResult._reduce)
                payload = payload[:-1] + (_light_environments(payload[-1]),)
            return PAYLOAD_FORMAT, payload, _defined_symbols(cres.library._get_module_for_linking())

        def rebuild(self, target_context, data):
            if not (isinstance(data, tuple) and len(data) == 3 and data[0] == PAYLOAD_FORMAT):
                return None  # not written here (the index stamp keeps other formats out): compile afresh
            _, payload, defined = data
            codegen = target_context.codegen()
            if lazy and payload[0][1] == "object" and codegen._library_class is jit_library:
                codegen.unserialize_library = lambda state: unserialize(codegen, state, defined)
                try:  # numba holds its compiler lock here: no other load or compile runs meanwhile
                    return compiler.CompileResult._rebuild(target_context, *payload)
                except (AttributeError, TypeError):  # numba's internals are not the ones followed
                    pass
                finally:
                    del codegen.unserialize_library
            return compiler.CompileResult._rebuild(target_context, *payload)  # numba's own way

    return KeyedCacheImpl


def _function_cache_class(impl):
    from numba.core.caching import FunctionCache

    class KeyedFunctionCache(FunctionCache):
        """numba's function cache in :func:`module_cache_dir`, set up on first use."""

        _impl_class = impl

        def __init__(self, py_func):  # deferred: nothing is hashed or created at import
            self._py_func = py_func
            self._name = repr(py_func)
            self._ready = False
            self._enabled = True

        def _setup(self):
            if not self._ready:
                enabled = self._enabled
                FunctionCache.__init__(self, self._py_func)
                self._enabled = enabled
                self._ready = True

        @property
        def cache_path(self):
            self._setup()
            return self._cache_path

        def load_overload(self, sig, target_context):
            """The cached kernel for ``sig``, or None; the target context is not refreshed.

            numba's own ``load_overload`` refreshes the target context first, which installs
            every typing and lowering registry numba has (importing most of its modules): what a
            *compile* needs, and numba's compiler refreshes the context itself before it compiles.
            A cached kernel is rebuilt from its machine code and needs only numba's runtime (NRT)
            to be set up, which is done here (:func:`initialize_runtime`); a miss goes on to
            numba's compile as usual.
            """
            self._setup()
            initialize_runtime(target_context)  # once per process; cheap after the first call
            with self._guard_against_spurious_io_errors():
                return self._load_overload(sig, target_context)

        def save_overload(self, sig, data):
            self._setup()
            return FunctionCache.save_overload(self, sig, data)

        def flush(self):
            self._setup()
            return FunctionCache.flush(self)

    return KeyedFunctionCache


@functools.lru_cache(maxsize=1)
def keyed_cache_class():
    """The numba ``FunctionCache`` subclass omniloc's kernels use (built on first call)."""
    return _numba_classes()


def enable(dispatcher) -> None:
    """Give a numba dispatcher made with ``cache=False`` omniloc's keyed cache."""
    if _module_file(dispatcher.py_func.__module__) is None:  # not a module of this package: numba's own
        dispatcher.enable_caching()
        return
    dispatcher._cache = keyed_cache_class()(dispatcher.py_func)


def describe() -> str:
    """One line: the cache root and whether it is the user's ``NUMBA_CACHE_DIR``."""
    config = sys.modules.get("numba.core.config")
    user = config.CACHE_DIR if config is not None else os.environ.get("NUMBA_CACHE_DIR", "")
    origin = "NUMBA_CACHE_DIR" if user else "default"
    return f"{cache_root()} ({origin}); python {sys.version_info[0]}.{sys.version_info[1]}"

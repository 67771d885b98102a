"""numba's caches of the kernels are renewed when a kernel source changes."""

from __future__ import annotations

from pathlib import Path

import pytest

import isa_data
from isa_data import _kernel_cache as kc

PACKAGE = Path(isa_data.__file__).parent


def test_the_list_holds_every_module_with_kernels():
    using = {p.relative_to(PACKAGE).as_posix() for p in PACKAGE.rglob("*.py")
             if "njit" in p.read_text() and p.name != "_kernel_cache.py"}
    assert set(kc.KERNEL_MODULES) == using


def _tree(tmp_path: Path) -> tuple[Path, list[str]]:
    root = tmp_path / "pkg"
    (root / "sub").mkdir(parents=True)
    (root / "a.py").write_text("def f(): pass\n")
    (root / "sub" / "b.py").write_text("def g(): pass\n")
    return root, ["a.py", "sub/b.py"]


def _caches(root: Path) -> list[Path]:
    files = [root / "__pycache__" / "a.f-1.py311.nbi", root / "__pycache__" / "a.f-1.py311.1.nbc",
             root / "sub" / "__pycache__" / "b.g-1.py311.nbi"]
    for f in files:
        f.parent.mkdir(exist_ok=True)
        f.write_bytes(b"compiled")
    return files


def test_caches_go_when_any_kernel_source_changes(tmp_path):
    root, modules = _tree(tmp_path)
    other = root / "__pycache__" / "other.h-1.py311.nbi"
    pyc = root / "__pycache__" / "a.cpython-311.pyc"
    files = _caches(root)
    for f in (other, pyc):
        f.write_bytes(b"keep")
    assert kc.renew(root, modules)  # nothing stamped yet: renewed
    assert not any(f.exists() for f in files)
    assert other.exists() and pyc.exists()  # not the kernels' caches
    files = _caches(root)
    assert not kc.renew(root, modules)  # unchanged: kept
    assert all(f.exists() for f in files)
    # A change to b alone renews a's caches too: a kernel of a may have b's inside.
    (root / "sub" / "b.py").write_text("def g(): return 1\n")
    assert kc.renew(root, modules)
    assert not any(f.exists() for f in files)
    assert not kc.renew(root, modules)


def test_caches_under_numba_cache_dir_go_too(tmp_path):
    root, modules = _tree(tmp_path)
    kc.renew(root, modules)
    cache_root = tmp_path / "numba-cache"
    folder = kc.cache_dirs(root / "a.py", str(cache_root))[1]
    folder.mkdir(parents=True)
    stale = folder / "a.f-1.py311.nbi"
    stale.write_bytes(b"compiled")
    (root / "a.py").write_text("def f(): return 2\n")
    assert kc.renew(root, modules, cache_root=str(cache_root))
    assert not stale.exists()


def test_the_folder_under_numba_cache_dir_is_numbas():
    caching = pytest.importorskip("numba.core.caching")
    locator = getattr(caching, "UserProvidedCacheLocator", None)
    if locator is None:
        pytest.skip("this numba names its locators otherwise")
    source = PACKAGE / "generator" / "_ellipse_kernels.py"
    got = kc.cache_dirs(source, "/cache")[1]
    assert got == Path("/cache") / locator.get_suitable_cache_subpath(str(source))


def test_an_unwritable_stamp_renews_nothing_and_never_raises(tmp_path, monkeypatch):
    root, modules = _tree(tmp_path)
    (root / "sub" / "__pycache__").mkdir()
    cached = root / "sub" / "__pycache__" / "b.g-1.py311.nbi"
    cached.write_bytes(b"compiled")
    (root / "__pycache__").write_text("a file where the folder would be")
    assert not kc.renew(root, modules)
    assert cached.exists()

    def broken(*args, **kwargs):
        raise RuntimeError("any failure")

    monkeypatch.setattr(kc, "renew", broken)
    kc.renew_quietly()  # the import of the package must go on

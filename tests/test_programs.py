"""Compiled programs (``hybrid/programs.py``): importing the package asks XLA for its elemental
emitters, unless the user says otherwise; the mapping count is read, and compiled programs
are released past the bound, not before; a ``saved`` program is loaded by a new process without
tracing, equals the function it saves, is keyed by every static input and shape, runs as itself
under transformations, and is exported again when its file is damaged; its compiled code is
kept for the machine, reused by a program that only changed its key, compiled again when
damaged, and runs in a new process with LAPACK's kernels set up; programs unused for 30 days and
killed writers' temporaries are deleted."""

import os
import subprocess
import sys
import textwrap
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tcaacg_jax as tc
from tcaacg_jax.hybrid import programs


def test_importing_the_package_asks_xla_for_its_elemental_emitters(monkeypatch):
    """The package's import set the flag (this process computed nothing with JAX before:
    conftest imports it first); a user's own setting of the option stands, and a jaxlib that
    was not measured gets no flag (XLA would abort on one it does not know)."""
    assert programs.ELEMENTAL_EMITTERS in os.environ["XLA_FLAGS"].split()
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
    assert programs.prefer_elemental_emitters()  # first: XLA reads no flag after the word without "--"
    assert (
        os.environ["XLA_FLAGS"]
        == f"{programs.ELEMENTAL_EMITTERS} --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    )
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")
    assert not programs.prefer_elemental_emitters()
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"
    monkeypatch.delenv("XLA_FLAGS")
    monkeypatch.setattr(programs, "MEASURED_JAXLIB", ())
    assert not programs.prefer_elemental_emitters() and "XLA_FLAGS" not in os.environ


@pytest.mark.skipif(programs.mapping_limit() is None, reason="no /proc here")
def test_release_if_crowded_releases_compiled_programs_past_the_bound_only():
    f = jax.jit(lambda x: jnp.sin(x) + 1)
    f(jnp.ones(3))
    assert programs.memory_mappings() > 0 and programs.rss_bytes() > 0
    assert not programs.release_if_crowded(fraction=1.0)
    assert f._cache_size() == 1
    assert programs.release_if_crowded(fraction=0.0)
    assert f._cache_size() == 0


class Pair(eqx.Module):
    total: jax.Array
    parts: tuple


TRACES = []


@programs.saved
@eqx.filter_jit
def _stepped(q, params, n: int, scale: float = 2.0):
    """A small jitted function of a state, a Params and statics, counting its traces."""
    TRACES.append(n)

    def body(x, _):
        return x * params.k / (1.0 + params.k) + scale, None

    x, _ = jax.lax.scan(body, q, length=n)
    return Pair(total=jnp.sum(x), parts=(x, jnp.asarray(n)))


def _plain(q, params, n, scale=2.0):
    x = q
    for _ in range(n):
        x = x * params.k / (1.0 + params.k) + scale
    return np.asarray(x)


@pytest.fixture
def saved_here(tmp_path, monkeypatch):
    """Saved programs go to ``tmp_path``, and none is in memory yet."""
    monkeypatch.setattr(programs, "_folder", lambda: tmp_path)
    monkeypatch.setattr(programs, "_SAVED", {})


def test_a_saved_program_is_loaded_by_a_new_process_without_tracing(tmp_path, saved_here):
    p = tc.Params(k=3.0)
    q = jnp.array([1.0, 2.0, 3.0])
    TRACES.clear()
    out = _stepped(q, p, 4)
    assert TRACES and len(list(tmp_path.glob("*.program"))) == 1
    assert len(list(tmp_path.glob("*.executable"))) == 1  # its code for this machine
    np.testing.assert_allclose(out.parts[0], _plain(q, p, 4), rtol=1e-15)
    assert isinstance(out, Pair) and int(out.parts[1]) == 4
    # As a new process does: nothing in memory (no trace cached either), the file on disk.
    programs._SAVED.clear()
    jax.clear_caches()
    TRACES.clear()
    again = _stepped(q + 1, p, 4)
    assert TRACES == []
    np.testing.assert_allclose(again.parts[0], _plain(q + 1, p, 4), rtol=1e-15)
    # Other statics (a count, a keyword, a mode) and other shapes are other programs.
    _stepped(q, p, 5)
    _stepped(q, p, 4, scale=1.0)
    _stepped(q[:2], p, 4)
    _stepped(q, tc.Params(k=3.0, mode="passive"), 4)
    assert len(list(tmp_path.glob("*.program"))) == 5
    # numpy inputs run the same program; a static equal in value but not in type (2, 2.0) does not.
    np.testing.assert_allclose(_stepped(np.asarray(q), p, 4).parts[0], _plain(q, p, 4), rtol=1e-15)
    assert len(list(tmp_path.glob("*.program"))) == 5
    _stepped(q, p, 4, scale=2)
    assert len(list(tmp_path.glob("*.program"))) == 6
    # Inside jit, vmap or a derivative the function runs as itself.
    TRACES.clear()
    grad = jax.grad(lambda k: _stepped(q, tc.Params(k=k), 4).total)(3.0)
    assert TRACES and np.isfinite(grad)
    batched = jax.vmap(lambda x: _stepped(x, p, 4).total)(jnp.stack([q, q + 1]))
    np.testing.assert_allclose(batched, [_plain(q, p, 4).sum(), _plain(q + 1, p, 4).sum()], rtol=1e-15)


def test_a_damaged_program_file_is_exported_again(tmp_path, saved_here):
    p, q = tc.Params(k=3.0), jnp.array([1.0, 2.0, 3.0])
    _stepped(q, p, 3)
    (path,) = tmp_path.glob("*.program")
    path.write_bytes(path.read_bytes()[:50])
    programs._SAVED.clear()
    jax.clear_caches()
    TRACES.clear()
    np.testing.assert_allclose(_stepped(q, p, 3).parts[0], _plain(q, p, 3), rtol=1e-15)
    assert TRACES and path.stat().st_size > 50


def test_compiled_code_is_reused_by_a_new_key_and_compiled_again_when_damaged(tmp_path, saved_here, monkeypatch):
    p, q = tc.Params(k=3.0), jnp.array([1.0, 2.0, 3.0])
    _stepped(q, p, 6)
    (code,) = tmp_path.glob("*.executable")
    # An edit of the package keys every program anew; one whose code did not change keeps it.
    monkeypatch.setattr(programs, "source_hash", lambda: "another source")
    edited = programs.saved(_stepped.__wrapped__)  # as a new process would key it
    programs._SAVED.clear()
    long_ago = time.time() - 86400
    os.utime(code, (long_ago, long_ago))
    np.testing.assert_allclose(edited(q, p, 6).parts[0], _plain(q, p, 6), rtol=1e-15)
    assert len(list(tmp_path.glob("*.program"))) == 2 and list(tmp_path.glob("*.executable")) == [code]
    assert time.time() - code.stat().st_mtime < 60  # loaded
    code.write_bytes(code.read_bytes()[:100])
    programs._SAVED.clear()
    np.testing.assert_allclose(_stepped(q, p, 6).parts[0], _plain(q, p, 6), rtol=1e-15)
    assert code.stat().st_size > 1000  # written again


def test_saved_code_with_lapack_calls_runs_in_a_new_process(tmp_path):
    """Loaded as code, a program skips the lowering that sets up LAPACK's kernels on a CPU;
    run without them, its linear solve crashed the process (SIGSEGV)."""
    script = tmp_path / "solve.py"
    script.write_text(
        textwrap.dedent(
            f"""
            import jax, jax.numpy as jnp, numpy as np, equinox as eqx
            import tcaacg_jax
            from tcaacg_jax.hybrid import programs
            jax.config.update("jax_compilation_cache_dir", {str(tmp_path / "cache")!r})

            @programs.saved
            @eqx.filter_jit
            def solve(a, b):
                return jnp.linalg.solve(a, b), jnp.linalg.eigvals(a)

            x, eigenvalues = solve(np.array([[2.0, 1.0], [0.0, 4.0]]), np.array([1.0, 2.0]))
            print(np.asarray(x).tolist(), sorted(np.asarray(eigenvalues).real.tolist()))
            """
        )
    )
    runs = [subprocess.run([sys.executable, str(script)], capture_output=True, text=True) for _ in range(2)]
    assert len(list((tmp_path / "cache" / "exported").glob("*.executable"))) == 1
    for run in runs:  # compiled, then loaded as code
        assert run.returncode == 0, run.stderr
        assert run.stdout.strip() == "[0.25, 0.5] [2.0, 4.0]"


def test_without_a_persistent_cache_nothing_is_saved(tmp_path, monkeypatch):
    monkeypatch.setattr(programs, "_folder", lambda: None)
    monkeypatch.setattr(programs, "_SAVED", {})
    TRACES.clear()
    _stepped(jnp.array([1.0, 2.0]), tc.Params(k=3.0), 2)
    assert TRACES and programs._SAVED == {}


def test_unused_programs_and_stale_temporaries_are_deleted_once_per_process(tmp_path, saved_here, monkeypatch):
    monkeypatch.setattr(programs, "_TIDIED", set())
    p, q = tc.Params(k=3.0), jnp.array([1.0, 2.0, 3.0])
    _stepped(q, p, 2)  # a program in use
    (used,) = tmp_path.glob("*.program")
    month, days = time.time() - 31 * 86400, time.time() - 10 * 86400
    os.utime(used, (days, days))  # last loaded 10 days ago; loaded again below
    old, recent = tmp_path / "_other-old.program", tmp_path / "_other-recent.program"
    temporary = tmp_path / "._other-x.program.abc.tmp.program"
    for path in (old, recent, temporary):
        path.write_bytes(b"x")
    os.utime(old, (month, month))
    os.utime(temporary, (time.time() - 3600,) * 2)
    programs._SAVED.clear()
    programs._TIDIED.clear()
    TRACES.clear()
    _stepped(q, p, 2)
    assert TRACES == []  # loaded, not exported again
    assert not old.exists() and not temporary.exists() and recent.exists()
    assert used.exists() and time.time() - used.stat().st_mtime < 60
    old.write_bytes(b"x")
    os.utime(old, (month, month))
    _stepped(q, p, 3)  # the same process: not tidied again
    assert old.exists()


def test_a_new_process_imports_no_solver_and_checks_its_inputs_without_compiling():
    """What every command pays before its saved programs run: importing the package loads no
    diffrax, optimistix, lineax or optax (imported where a solve is traced or the optimiser
    runs), and building parameters and the host-side checks and starts of ``walk`` evaluate on
    the host (``model.params.namespace``), where each ``jax.numpy`` operation would compile a
    program of its own. The one eager operation at the end shows that compiles are seen."""
    code = textwrap.dedent(
        """
        import logging, sys
        import jax, numpy as np
        import tcaacg_jax as tc
        from tcaacg_jax.analysis.search import coarse_starts, default_start

        compiled = []
        handler = logging.Handler()
        handler.emit = lambda r: compiled.append(r.getMessage()) if r.getMessage().startswith("Compiling") else None
        logging.getLogger("jax").addHandler(handler)
        with jax.log_compiles():
            for mode in ("spring", "passive"):
                p = tc.Params(k=100.0, r0=0.11, trig=-0.25, mode=mode)
                tc.check_state(default_start(p), p)
                coarse_starts(p)
                float(p.on_host().energy_per_step)
            checks = len(compiled)
            jax.numpy.sin(np.ones(2))
        print(sorted(m for m in ("diffrax", "optimistix", "lineax", "optax") if m in sys.modules), checks, len(compiled))
        """
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["[]", "0", "1"]

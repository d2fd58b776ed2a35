"""Worker processes: vector envs, the parent never loading libsumo, libsumo beside pyarrow."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np

from hcrmp_data.sim import make_vec_env


def test_vector_env_steps_in_worker_processes(tmp_path) -> None:  # noqa: ANN001
    envs = make_vec_env("merging", "low", num_envs=2, log_dir=str(tmp_path))
    try:
        obs, infos = envs.reset(seed=[1, 2])
        assert obs.shape == (2, 104) and not np.array_equal(obs[0], obs[1]) or infos["episode_seed"][0] == 1
        for _ in range(5):
            obs, rewards, terminated, truncated, infos = envs.step(np.zeros((2, 2), dtype=np.float32))
        assert rewards.shape == (2,) and "rewards" in infos
    finally:
        envs.close()


def test_parent_of_a_vector_env_never_imports_libsumo(tmp_path) -> None:  # noqa: ANN001
    code = textwrap.dedent(f"""
        import sys, numpy as np
        from hcrmp_data.sim import make_vec_env
        envs = make_vec_env("overtaking", "low", num_envs=2, log_dir={str(tmp_path)!r})
        envs.reset(seed=0)
        envs.step(np.zeros((2, 2), dtype=np.float32))
        envs.close()
        assert "libsumo" not in sys.modules, "the parent imported libsumo"
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


def test_libsumo_and_pyarrow_in_one_process_either_order(tmp_path) -> None:  # noqa: ANN001
    for first in ("import pyarrow", "from hcrmp_data.sim.sumo import _libsumo; _libsumo()"):
        code = textwrap.dedent(f"""
            {first}
            import numpy as np, pyarrow as pa, pyarrow.parquet as pq
            from hcrmp_data.sim.env import HcrmpDrivingEnv
            env = HcrmpDrivingEnv("overtaking", "low", log_dir={str(tmp_path)!r})
            obs, _ = env.reset(seed=0)
            rows = [env.step(np.zeros(2, dtype=np.float32))[0] for _ in range(20)]
            env.close()
            pq.write_table(pa.table({{"obs": [r.tolist() for r in rows]}}), {str(tmp_path / "t.parquet")!r})
            assert pq.read_table({str(tmp_path / "t.parquet")!r}).num_rows == 20
            print("ok")
        """)
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


def test_sumo_messages_stay_off_the_terminal(tmp_path) -> None:  # noqa: ANN001
    code = textwrap.dedent(f"""
        import numpy as np
        from hcrmp_data.sim.env import HcrmpDrivingEnv
        env = HcrmpDrivingEnv("trilemma", "high", log_dir={str(tmp_path)!r})
        env.reset(seed=0)
        for _ in range(100):  # hard control provokes SUMO warnings
            _, _, te, tr, _ = env.step(np.array([-1.0, 1.0], dtype=np.float32))
            if te or tr:
                break
        env.close()
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout == "" and out.stderr == ""
    assert list(tmp_path.glob("sumo-trilemma-*.log"))

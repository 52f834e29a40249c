"""The command line on bad input: the project's own errors end every command with one line
``error: <message>`` on stderr and exit code 2, never a traceback; any other exception keeps its traceback."""
import ast
import builtins
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pharl_lib import pipeline
from pharl_lib.__main__ import STAGES, main
from pharl_lib.errors import PharlError

REPO = Path(__file__).resolve().parents[1]
DATA_VARS = [f"PHARL_DATA_{d}" for d in ("SIMFALL", "LE2I", "URFD", "CAUCAFALL", "GMDCSA24")]


@pytest.fixture
def clean_env(artifacts, monkeypatch, tmp_path):
    """No dataset root or profile from the environment; an empty folder to point roots at."""
    for var in DATA_VARS + ["PHARL_PROFILE"]:
        monkeypatch.delenv(var, raising=False)
    (tmp_path / "empty").mkdir()
    return tmp_path / "empty"


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    return lines[0]


# (stage, argv after the stage, environment, what the line says); the root errors are raised inside the stage
CASES = [
    ("benchmark", ["--datasets", "le2i"], {}, "data.roots.le2i is not set: point PHARL_DATA_LE2I"),
    ("windows", ["--datasets", "le2i"], {"PHARL_DATA_LE2I": "EMPTY"}, "no Le2i scene folder found"),
    ("pose", ["--datasets", "gmdcsa24"], {"PHARL_DATA_GMDCSA24": "EMPTY"}, "EMPTY"),
    ("motion", ["--set", "motion.nosuch=1"], {}, "unknown config field 'motion.nosuch'"),
    ("contacts", ["--executor", "bogus://x"], {}, "'bogus://x' is not 'local' or 'dask://HOST:PORT'"),
    ("labels", ["--profile", "nosuch"], {}, "'nosuch' is not one of"),
    ("clips", ["--set", "clips.width=abc"], {}, "invalid config field 'clips.width'"),
    ("data", ["--datasets", "urfd"], {"PHARL_DATA_URFD": "EMPTY"}, "EMPTY"),
    ("train", ["--datasets", "caucafall"], {}, "data.roots.caucafall is not set"),
    ("train", ["--method", "nosuch"], {}, "nosuch"),
    ("train", ["--seed", "x"], {}, "--seed 'x'"),
]


@pytest.mark.parametrize("stage, args, env, says", CASES, ids=[f"{c[0]}-{c[1][-1]}" for c in CASES])
def test_a_project_error_is_one_line_and_exit_code_2(stage, args, env, says, clean_env, monkeypatch, capsys):
    for k, v in env.items():
        monkeypatch.setenv(k, str(clean_env) if v == "EMPTY" else v)
    assert main([stage, "--profile", "smoke", *args]) == 2
    line = one_error_line(capsys)
    assert says.replace("EMPTY", str(clean_env)) in line, line


def test_every_stage_command_has_a_bad_input_case():
    assert set(STAGES) <= {c[0] for c in CASES}


def test_embed_with_a_missing_run_folder(clean_env, tmp_path, capsys):
    assert main(["embed", "clip.mp4", "--run", str(tmp_path / "nope")]) == 2
    assert one_error_line(capsys) == f"error: {tmp_path / 'nope'}: run folder does not exist"


def test_a_bug_keeps_its_traceback(clean_env, monkeypatch):
    def broken(cfg, progress=True):
        raise KeyError("a genuine bug")

    monkeypatch.setattr(pipeline, "benchmark", broken)
    with pytest.raises(KeyError, match="a genuine bug"):
        main(["benchmark", "--profile", "smoke"])


def test_a_multi_line_message_is_printed_on_one_line(clean_env, monkeypatch, capsys):
    from pharl_lib.data.benchmark import BenchmarkError

    def broken(cfg, progress=True):
        raise BenchmarkError("first line\n  second line")

    monkeypatch.setattr(pipeline, "benchmark", broken)
    assert main(["benchmark", "--profile", "smoke"]) == 2
    assert one_error_line(capsys) == "error: first line second line"


def test_every_error_class_of_the_project_is_a_pharl_error():
    """Every exception class defined in pharl_lib derives from PharlError, so the CLI prints it as one line
    (read from the source, so a class in a module no command imports is checked too)."""
    builtin = {n for n, v in vars(builtins).items() if isinstance(v, type) and issubclass(v, BaseException)}
    bases = {}
    for path in (REPO / "pharl_lib").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                bases[node.name] = {ast.unparse(b).split(".")[-1] for b in node.bases}

    def ancestors(name, seen=()):
        out = set(bases.get(name, ()))
        for b in list(out):
            if b not in seen:
                out |= ancestors(b, (*seen, name))
        return out

    errors = {n for n in bases if ancestors(n) & builtin} - {"PharlError"}
    assert len(errors) >= 15
    assert not {n for n in errors if "PharlError" not in ancestors(n)}, "not derived from PharlError"
    assert issubclass(PharlError, Exception) and not issubclass(PharlError, ValueError)


def test_no_traceback_reaches_the_terminal(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in DATA_VARS + ["PHARL_PROFILE"]}
    env["PHARL_ARTIFACTS"] = str(tmp_path / "artifacts")
    p = subprocess.run([sys.executable, "-m", "pharl_lib", "benchmark", "--profile", "smoke", "--datasets", "le2i"],
                       cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip().splitlines() == ["error: data.roots.le2i is not set: point PHARL_DATA_LE2I at the le2i root"]

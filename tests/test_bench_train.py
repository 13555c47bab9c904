"""benchmarks/bench_train.py's lookup of herdctl's names across layouts (issue 20): a --baseline tree from
before the package's reorganisation keeps them in other modules, and the same script must train both."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import bench_train  # noqa: E402


def test_this_trees_names_are_found_in_their_modules() -> None:
    from herdctl.config.hydra import compose
    from herdctl.train.callback import CurriculumCallback
    from herdctl.train.plan import plan_training

    assert bench_train.herdctl_api("compose") is compose
    assert bench_train.herdctl_api("plan_training") is plan_training
    assert bench_train.herdctl_api("CurriculumCallback") is CurriculumCallback


@pytest.fixture
def layouts(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A package ``oldlayout`` whose names live where an older herdctl kept them: ``thing`` only in
    ``oldlayout.old``, and ``broken`` in a module whose own import fails."""
    package = tmp_path / "oldlayout"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "old.py").write_text("thing = 'from old'\n")
    (package / "empty.py").write_text("")
    (package / "broken.py").write_text("import no_such_dependency_xyz\nbroken = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(
        bench_train,
        "API_MODULES",
        {
            "thing": ("oldlayout.new", "oldlayout.old"),
            "missing": ("oldlayout.new", "oldlayout.empty"),
            "broken": ("oldlayout.broken", "oldlayout.old"),
        },
    )
    return package


def test_a_name_falls_back_to_the_older_module(layouts: Path) -> None:
    assert bench_train.herdctl_api("thing") == "from old"


def test_a_name_in_no_module_is_refused_naming_the_modules_tried(layouts: Path) -> None:
    with pytest.raises(SystemExit, match=r"defines no missing in oldlayout\.new or oldlayout\.empty"):
        bench_train.herdctl_api("missing")


def test_a_module_whose_own_import_fails_is_an_error_not_a_fallback(layouts: Path) -> None:
    with pytest.raises(ModuleNotFoundError, match="no_such_dependency_xyz"):
        bench_train.herdctl_api("broken")

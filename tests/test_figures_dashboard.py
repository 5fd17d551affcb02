"""End to end: a CMFBO study with the project's figures and trial artifacts in optuna-dashboard.

Runs a small CMFBO study with :class:`optuna_cmfbo.figures.DashboardFigures` and per-trial
artifacts (:mod:`objectives.reporting.trial_artifacts`) on a SQLite file, starts optuna-dashboard
on a free loopback port, opens the study page in headless Chromium (Debian's ``chromium`` and
``chromium-driver`` packages, driven by selenium; nothing is downloaded) and checks that every
figure of the project renders as a plotly plot, that the browser logged no JavaScript error, and
that a trial's artifacts are listed on the trials page. Screenshots go to ``tmp_path``, or to the
folder named by the environment variable ``CMFBO_SCREENSHOT_DIR``.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import pytest

from optuna_cmfbo import CMFBOSampler, CostBudget
from optuna_cmfbo.figures import FIGURE_IDS, DashboardFigures

pytest.importorskip("optuna_dashboard")
webdriver = pytest.importorskip("selenium.webdriver")

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
pytestmark = [
    pytest.mark.slow,
    # Skipped on a machine without the browser, never in CI (.ci/run installs it).
    pytest.mark.skipif(
        not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()) and not os.environ.get("CI"),
        reason="needs Debian's chromium and chromium-driver (apt-get install chromium "
        "chromium-driver; .ci/run installs them)",
    ),
]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _objective(store: Any) -> Any:
    """Curriculum-shaped toy task whose trials leave a learning curve, as the RL objectives do."""
    from objectives.reporting.trial_artifacts import upload_trial_artifacts

    def objective(trial: optuna.Trial) -> float:
        z = trial.suggest_float("z", 0.0, 1.0)
        x = trial.suggest_float("x", 0.0, 1.0)
        y = trial.suggest_float("y", 0.0, 1.0)
        iterations = 5 + int(10 * z)
        history = [
            {
                "iteration": i,
                "samples": 100 * (i + 1),
                "mean_return": (i + 1) / iterations,
                "mean_step_reward": 0.5 * (i + 1) / iterations,
            }
            for i in range(iterations)
        ]
        value = float(np.exp(-((x - 0.7 + 0.4 * z) ** 2 + (y - 0.5) ** 2) / 0.05))
        trial.set_user_attr("cost", 100.0 * iterations)
        trial.set_user_attr("checkpoint", f"trial_{trial.number}.pt")
        trial.set_user_attr("stop_reason", "max_samples")
        if "warm_start_trial" in trial.user_attrs:
            trial.set_user_attr("warm_started_from", trial.user_attrs["warm_start_trial"])
        upload_trial_artifacts(trial, store, history=history, checkpoint=None, value=value, z=z)
        return value

    return objective


@pytest.fixture(scope="module")
def dashboard(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, optuna.Study]]:
    from optuna.artifacts import FileSystemArtifactStore

    folder = tmp_path_factory.mktemp("dashboard")
    url = f"sqlite:///{folder / 'study.db'}"
    artifacts = folder / "study_artifacts"
    artifacts.mkdir()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        storage=url,
        study_name="cmfbo-dashboard",
        direction="maximize",
        sampler=CMFBOSampler(seed=0, n_startup_trials=3),
    )
    figures = DashboardFigures()
    store = FileSystemArtifactStore(str(artifacts))
    study.optimize(_objective(store), callbacks=[CostBudget(12_000), figures])
    figures.refresh(study)
    port = _free_port()
    command = [
        sys.executable, "-m", "optuna_dashboard._cli", url,
        "--host", "127.0.0.1", "--port", str(port), "--artifact-dir", str(artifacts), "--quiet",
    ]  # fmt: skip
    if shutil.which("optuna-dashboard"):
        command = ["optuna-dashboard", *command[3:]]
    server = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                urllib.request.urlopen(f"{base}/api/studies", timeout=2).close()
                break
            except OSError:
                if time.monotonic() > deadline or server.poll() is not None:
                    raise RuntimeError("optuna-dashboard did not start") from None
                time.sleep(0.3)
        yield base, study
    finally:
        server.terminate()
        server.wait(timeout=30)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for argument in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--window-size=1400,3000",
    ):
        options.add_argument(argument)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(120)
    try:
        yield driver
    finally:
        driver.quit()


def _screenshot_dir(tmp_path: Path) -> Path:
    folder = Path(os.environ.get("CMFBO_SCREENSHOT_DIR", tmp_path))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _wait(condition: Any, timeout: float = 90.0) -> Any:
    deadline = time.monotonic() + timeout
    while True:
        result = condition()
        if result or time.monotonic() > deadline:
            return result
        time.sleep(0.5)


def _js_errors(driver: Any) -> list[dict[str, Any]]:
    return [entry for entry in driver.get_log("browser") if entry["level"] == "SEVERE"]


def test_the_study_page_renders_every_figure_without_a_js_error(
    dashboard: tuple[str, optuna.Study], browser: Any, tmp_path: Path
) -> None:
    base, study = dashboard
    browser.get(f"{base}/dashboard/studies/{study._study_id}")

    def plotted() -> dict[str, int]:
        found = {}
        for figure_id in FIGURE_IDS.values():
            divs = browser.find_elements("id", f"user-defined-plot:{figure_id}")
            if divs:
                found[figure_id] = len(divs[0].find_elements("css selector", "svg.main-svg"))
        return found

    found = _wait(lambda: (f := plotted()) and len(f) == len(FIGURE_IDS) and all(f.values()) and f)
    assert found and set(found) == set(FIGURE_IDS.values()), found
    assert all(n > 0 for n in found.values())
    text = browser.find_element("tag name", "body").text
    answer = study.user_attrs["cmfbo_answer"]
    assert "The answer at full difficulty (z = 1)" in text
    assert answer in text  # the study user attribute, beside the Best Trial card
    browser.save_screenshot(str(_screenshot_dir(tmp_path) / "dashboard_study.png"))
    assert _js_errors(browser) == []


def test_a_trials_artifacts_and_note_are_listed(
    dashboard: tuple[str, optuna.Study], browser: Any, tmp_path: Path
) -> None:
    base, study = dashboard
    browser.get(f"{base}/dashboard/studies/{study._study_id}/trials")
    body = _wait(
        lambda: "learning_curve.png" in (t := browser.find_element("tag name", "body").text) and t
    )
    assert body, "no artifact listed on the trials page"
    assert "Artifacts" in body and "learning_curve.csv" in body
    assert "Trial 0: COMPLETE" in body  # the trial note
    assert "Difficulty: z = 0 of 1" in body
    browser.save_screenshot(str(_screenshot_dir(tmp_path) / "dashboard_trial.png"))
    assert _js_errors(browser) == []

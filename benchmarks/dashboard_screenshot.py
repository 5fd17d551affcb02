"""Screenshots of a study in optuna-dashboard, for docs/dashboard.md.

Starts optuna-dashboard on a free loopback port for ``--storage`` (with ``--artifact-dir``),
opens the study page and the trials page of one trial (default: the answer at full difficulty)
in headless Chromium (Debian's ``chromium`` and ``chromium-driver``, selenium) and writes them
as palette PNGs no wider than ``--width`` pixels, each under 200 KB, to ``--out``.

Usage::

    python -m cmfbo_cli optimize morphology --preset smoke --budget 3000 \\
        --storage sqlite:////tmp/shot/cmfbo.db
    python benchmarks/dashboard_screenshot.py --storage sqlite:////tmp/shot/cmfbo.db \\
        --study-name morphology-smoke --artifact-dir /tmp/shot/cmfbo_artifacts --out docs/img
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

import optuna

from optuna_cmfbo import best_trial
from optuna_cmfbo.figures import FIGURE_IDS


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _browser(height: int) -> Any:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        options.add_argument(argument)
    options.add_argument(f"--window-size=1400,{height}")
    return webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)


def _shrink(raw: Path, out: Path, width: int, limit: int = 200_000) -> Path:
    from PIL import Image

    image = Image.open(raw).convert("RGB")
    while True:
        scale = min(1.0, width / image.width)
        small = image.resize((int(image.width * scale), int(image.height * scale)))
        small.quantize(colors=256, method=Image.Quantize.FASTOCTREE).save(out, optimize=True)
        if out.stat().st_size < limit or width < 500:
            return out
        width = int(width * 0.85)


def _wait_for(driver: Any, text: str, timeout: float = 90.0) -> None:
    deadline = time.monotonic() + timeout
    while text not in driver.find_element("tag name", "body").text:
        if time.monotonic() > deadline:
            raise RuntimeError(f"{text!r} did not appear on {driver.current_url}")
        time.sleep(0.5)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--storage", required=True)
    parser.add_argument("--study-name", required=True)
    parser.add_argument("--artifact-dir", default=None)
    parser.add_argument("--trial", type=int, default=None, help="default: the answer at z = 1")
    parser.add_argument("--out", default="docs/img")
    parser.add_argument("--width", type=int, default=1000)
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.load_study(study_name=args.study_name, storage=args.storage)
    number = best_trial(study).number if args.trial is None else args.trial
    port = _free_port()
    command = ["optuna-dashboard", args.storage, "--host", "127.0.0.1", "--port", str(port)]
    if args.artifact_dir:
        command += ["--artifact-dir", args.artifact_dir]
    server = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        for _ in range(200):
            try:
                urllib.request.urlopen(f"{base}/api/studies", timeout=2).close()
                break
            except OSError:
                time.sleep(0.3)
        with tempfile.TemporaryDirectory() as tmp:
            driver = _browser(3300)
            try:
                driver.get(f"{base}/dashboard/studies/{study._study_id}")
                _wait_for(driver, "The answer at full difficulty")
                time.sleep(3)  # let plotly finish drawing
                ids = [
                    e.get_attribute("id")
                    for e in driver.find_elements("css selector", "[id^='user-defined-plot:']")
                ]
                print(
                    f"figures on the page: {sorted(ids)} (expected {sorted(FIGURE_IDS.values())})"
                )
                driver.save_screenshot(f"{tmp}/study.png")
            finally:
                driver.quit()
            driver = _browser(1500)
            try:
                driver.get(f"{base}/dashboard/studies/{study._study_id}/trials?numbers={number}")
                _wait_for(driver, f"Trial {number} (trial_id=")
                time.sleep(3)
                driver.save_screenshot(f"{tmp}/trial.png")
            finally:
                driver.quit()
            for name in ("study", "trial"):
                path = _shrink(Path(tmp) / f"{name}.png", out / f"dashboard_{name}.png", args.width)
                print(f"wrote {path} ({path.stat().st_size // 1024} KB)")
    finally:
        server.terminate()
        server.wait(timeout=30)


if __name__ == "__main__":
    main()

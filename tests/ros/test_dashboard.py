"""The labelling station (the dashboard `stork replay --dashboard` and `stork node --dashboard`
serve): a real headless Chromium drives the page (src/dashboard/page.html) against the real
binary: live posteriors, teaching labels and forgetting classes through the page, model files
appearing and disappearing. The HTTP API's refusals (token, origin, malformed or oversized
requests) are checked without a browser.

The browser tests need /usr/bin/chromium, /usr/bin/chromedriver and selenium in the ROS venv
(`bash scripts/setup_browser.sh`); without Chromium they are skipped, unless
STORK_BROWSER_TESTS=1 (CI), which makes a missing browser a failure.

The replay test takes a screenshot of the page with every section filled, into its temporary
directory (the path is printed); STORK_REFRESH_DASHBOARD_PNG=1 writes it to docs/dashboard.png,
the README's picture, instead:
    STORK_REFRESH_DASHBOARD_PNG=1 bash tests/ros/run.sh -k replay_teach"""
import http.client
import json
import os
import re
import signal
import subprocess
import time
import urllib.parse

import pytest

from conftest import DATASET, ROOT, NodeProcess, stork_binary
from helpers import FINGERS, JOINTS, Client, read_grasp

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
SMALL_BAG = ROOT / "bags/icub_small.mcap"
CONFIG = ROOT / "config/stork.yaml"
DOCS_SCREENSHOT = ROOT / "docs/dashboard.png"
URL_LINE = re.compile(rb"dashboard: (http://127\.0\.0\.1:(\d+)/#token=(\S+))")
WAIT_S = 60  # this VM is slow; every wait on the page or the server is generous


def expert_file(model_dir, label):
    """The model file of a class, named as src/model_file.rs `file_name` names it."""
    name = "".join(chr(b) if b < 128 and (chr(b).isalnum() or chr(b) in "_-" or (chr(b) == "." and i > 0))
                   else f"%{b:02X}" for i, b in enumerate(label.encode()))
    return model_dir / f"{name}.expert"


def wait_for(cond, timeout=WAIT_S, what="condition"):
    end = time.time() + timeout
    while time.time() < end:
        v = cond()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def dashboard_url(log, proc, offset=0):
    """(url, port, token) of the `dashboard: URL` line the process prints once listening."""
    def found():
        if proc.poll() is not None:
            raise AssertionError(f"stork exited ({proc.returncode}): {log.read_bytes()[offset:][-3000:].decode()}")
        m = URL_LINE.search(log.read_bytes()[offset:])
        return m and (m.group(1).decode(), int(m.group(2)), m.group(3).decode())
    return wait_for(found, what=f"the dashboard line in {log}")


class Replay:
    """`stork replay BAG --dashboard 127.0.0.1:0 ...`, its output in a log file."""

    def __init__(self, tmp_path, model_dir, labels="page", rate="4", bag=SMALL_BAG):
        self.log = tmp_path / "replay.log"
        self.logf = open(self.log, "wb")
        self.proc = subprocess.Popen(
            [stork_binary(), "replay", str(bag), "--dashboard", "127.0.0.1:0", "--rate", rate,
             "--labels", labels, "--model-dir", str(model_dir), "--config", str(CONFIG)],
            stdout=self.logf, stderr=subprocess.STDOUT)
        try:
            self.url, self.port, self.token = dashboard_url(self.log, self.proc)
        except BaseException:
            self.stop()
            raise

    def stop(self):
        """SIGTERM; the process must end by itself within 15 s (else it is killed and the
        return code is None)."""
        code = None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                code = self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        else:
            code = self.proc.returncode
        self.logf.close()
        return code


@pytest.fixture
def browser():
    if not os.path.exists(CHROMIUM):
        if os.environ.get("STORK_BROWSER_TESTS") == "1":
            pytest.fail(f"{CHROMIUM} is missing and STORK_BROWSER_TESTS=1: run bash scripts/setup_browser.sh")
        pytest.skip(f"{CHROMIUM} is missing: bash scripts/setup_browser.sh installs it "
                    "(STORK_BROWSER_TESTS=1 makes this a failure)")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.fail("selenium is missing from the ROS venv: run bash scripts/setup_browser.sh")

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ["--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1280,900"]:
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    try:
        driver.set_window_size(1280, 900)
        yield driver
    finally:
        driver.quit()


class Page:
    """The labelling station open in the browser."""

    def __init__(self, driver, url):
        from selenium.common.exceptions import NoSuchElementException, StaleElementReferenceException
        from selenium.webdriver.common.by import By
        from selenium.webdriver.support.ui import WebDriverWait

        self.d, self.By = driver, By
        self.ignored = (NoSuchElementException, StaleElementReferenceException)
        self.wait_cls = WebDriverWait
        driver.get(url)
        self.until(lambda d: "connected" in self.text("status"), "the event stream to open")
        # Every change of the current grasp's section, as drawn (one record per frame).
        driver.execute_script("""
            window.storkSamples = [];
            const id = (x) => document.getElementById(x);
            new MutationObserver(() => window.storkSamples.push({
                grasp: id('grasp').textContent, step: id('step').textContent,
                widths: [...document.querySelectorAll('#bars .bar .fill')].map((f) => f.style.width).join(' ')
            })).observe(id('current'), {subtree: true, childList: true, characterData: true, attributes: true});""")

    def until(self, cond, what, timeout=WAIT_S):
        return self.wait_cls(self.d, timeout, poll_frequency=0.1, ignored_exceptions=self.ignored).until(
            cond, f"timed out after {timeout} s waiting for {what}")

    def text(self, element_id):
        return self.d.find_element(self.By.ID, element_id).text

    def css(self, selector):
        return self.d.find_elements(self.By.CSS_SELECTOR, selector)

    def row(self, grasp_id):
        return self.d.find_element(self.By.CSS_SELECTOR, f'#log tr[data-grasp="{grasp_id}"]')

    def unlabelled_rows(self):
        """Grasp ids of the log's rows that have teach controls, newest first."""
        return self.d.execute_script(
            "return [...document.querySelectorAll('#log tr[data-grasp]')]"
            ".filter((r) => r.querySelector('input.teach-label')).map((r) => r.dataset.grasp)")

    def waiting_row(self, taught):
        """The id of the row the replay waits for (a grasp not taught yet)."""
        def found(d):
            ids = d.execute_script(
                "return [...document.querySelectorAll('#log tr[data-grasp]')].filter((r) =>"
                " r.querySelector('input.teach-label') && r.innerText.includes('replay waits for this label'))"
                ".map((r) => r.dataset.grasp)")
            ids = [g for g in ids if g not in taught]
            return ids[0] if ids else None
        return self.until(found, "a grasp the replay waits to have labelled")

    def teach(self, grasp_id, label=None):
        """Teaches through the row's controls (`label` typed, else the recorded label chosen);
        returns (label, the answer shown)."""
        seq = self.d.find_element(self.By.ID, "answer").get_attribute("data-seq")
        row = self.row(grasp_id)
        field = row.find_element(self.By.CSS_SELECTOR, "input.teach-label")
        if label is None:
            use = self.until(lambda d: [b for b in self.row(grasp_id).find_elements(
                self.By.CSS_SELECTOR, "button.use-recorded") if b.is_displayed()],
                f"the recorded label offered for grasp {grasp_id}")[0]
            use.click()
            label = field.get_attribute("value")
            assert label and use.text == f"use recorded: {label}", (label, use.text)
        else:
            field.clear()
            field.send_keys(label)
        row.find_element(self.By.CSS_SELECTOR, "button.teach").click()
        self.until(lambda d: d.find_element(self.By.ID, "answer").get_attribute("data-seq") != seq,
                   f"the answer to the label of grasp {grasp_id}")
        answer = self.text("answer")
        assert answer.startswith("saved: "), answer
        # The board shows the grasp labelled.
        self.until(lambda d: not self.row(grasp_id).find_elements(self.By.CSS_SELECTOR, "input.teach-label")
                   and f"taught: {label}" in self.row(grasp_id).text, f"grasp {grasp_id} shown labelled")
        return label, answer

    def samples(self, grasp_id):
        return [s for s in self.d.execute_script("return window.storkSamples")
                if s["grasp"] == str(grasp_id)]

    def console_errors(self):
        return [e for e in self.d.get_log("browser") if e["level"] == "SEVERE"]


def test_replay_teach_watch_and_forget_through_the_page(browser, tmp_path, model_dir):
    replay = Replay(tmp_path, model_dir, labels="page", rate="4")
    try:
        page = Page(browser, replay.url)
        assert page.text("source") == "replay"
        taught = {}  # grasp id -> label
        # The first grasp waits for its label; teach the recorded ones until two classes exist.
        while len(set(taught.values())) < 2:
            g = page.waiting_row(taught)
            label, answer = page.teach(g)
            taught[g] = label
            wait_for(lambda: expert_file(model_dir, label).exists(), what=f"{label}'s model file ({answer})")
            page.until(lambda d: page.css(f'#classes tr[data-class="{label}"]'), f"class {label} listed")
        two_classes_after = len(taught)
        # The following grasps are classified live among the known classes: teach them too,
        # until one of them showed its posterior move (the replay runs at 4x: a grasp lasts
        # about 0.3 s, so one grasp's drawn frames may be few).
        moved = None
        while moved is None or len(taught) < two_classes_after + 3:
            g = page.waiting_row(taught)
            row = page.row(g)
            decision = row.find_elements(page.By.CSS_SELECTOR, "td")[1].text
            assert decision in set(taught.values()), (g, decision, taught)
            s = page.samples(g)
            steps = [int(x["step"]) for x in s]
            if moved is None and len({x["widths"] for x in s if x["widths"]}) >= 2 and steps and max(steps) > min(steps):
                moved = g
            label, _ = page.teach(g)
            taught[g] = label
            assert len(taught) < 9, f"no grasp's bars moved between two frames: {page.samples(g)}"
        # A moment with every section filled: the posterior of the grasp the replay waits for,
        # the log, the classes, the running accuracy.
        g = page.waiting_row(taught)
        classes = sorted(set(taught.values()))
        page.until(lambda d: sorted(b.get_attribute("data-class") for b in page.css("#bars .bar")) == classes,
                   "a bar per class")
        widths = [float(f.value_of_css_property("width").rstrip("px")) for f in page.css("#bars .bar .fill")]
        assert max(widths) > 0, widths
        for f in page.css("#bars .bar .fill"):
            assert re.fullmatch(r"width: \d+(\.\d+)?%;", f.get_attribute("style")), f.get_attribute("style")
        assert len(page.css("#taxels .patch")) == 5
        assert re.fullmatch(r"\d+ of \d+ right", page.text("accuracy-figure")), page.text("accuracy-figure")
        refresh = os.environ.get("STORK_REFRESH_DASHBOARD_PNG") == "1"
        screenshot = DOCS_SCREENSHOT if refresh else tmp_path / "dashboard.png"
        assert browser.save_screenshot(str(screenshot))
        print(f"\ndashboard screenshot: {screenshot}")
        # Forget the first class taught: confirm, answer, file gone, row gone.
        victim = taught[next(iter(taught))]
        seq = browser.find_element(page.By.ID, "answer").get_attribute("data-seq")
        page.css(f'#classes tr[data-class="{victim}"] button.forget')[0].click()
        alert = page.until(lambda d: d.switch_to.alert, "the confirmation")
        assert alert.text == f"Forget class {victim}? Its expert is deleted.", alert.text
        alert.accept()
        page.until(lambda d: d.find_element(page.By.ID, "answer").get_attribute("data-seq") != seq, "the answer")
        assert "forgotten" in page.text("answer"), page.text("answer")
        wait_for(lambda: not expert_file(model_dir, victim).exists(), what=f"{victim}'s file deleted")
        page.until(lambda d: not page.css(f'#classes tr[data-class="{victim}"]'), f"{victim} unlisted")
        assert not page.console_errors(), page.console_errors()
        browser.get("about:blank")  # the page closes its stream before the server goes
        assert replay.stop() == 0, f"stork replay did not end cleanly on SIGTERM: {replay.log.read_text()[-2000:]}"
    finally:
        replay.stop()


@pytest.fixture
def node_with_dashboard(model_dir):
    node = NodeProcess(model_dir, extra=["--dashboard", "127.0.0.1:0"])
    offset = node.log.stat().st_size if node.log.exists() else 0
    node.start()
    try:
        url, _, _ = dashboard_url(node.log, node.proc, offset)
        yield node, url
    finally:
        node.stop()


def test_node_grasps_appear_and_are_taught_through_the_page(ros, browser, model_dir, node_with_dashboard):
    node, url = node_with_dashboard
    client = Client()
    try:
        client.wait_connected()
        page = Page(browser, url)
        assert page.text("source") == "node"
        client.send_grasp(read_grasp(DATASET / "book_1.txt"), 1)
        page.until(lambda d: page.row(1), "grasp 1 in the log")
        # No class known: a new object, whose label the node requested.
        assert client.spin_until(lambda: [r for r in client.label_requests if r.grasp_id == 1], 5.0)
        page.until(lambda d: "needs-label" in page.row(1).get_attribute("class"), "grasp 1 needing a label")
        badge = page.row(1).find_element(page.By.CSS_SELECTOR, ".badge.needs")
        assert "new object" in badge.get_attribute("title"), badge.get_attribute("title")
        _, answer = page.teach(1, "book")
        assert answer.count("new class") == 1, answer
        wait_for(lambda: expert_file(model_dir, "book").exists(), what="book's model file")
        assert list(client.list_classes().classes) == ["book"]
        page.until(lambda d: page.css('#classes tr[data-class="book"]'), "book listed")
        # A second grasp, one slice per 0.1 s: its posterior is drawn step by step.
        slices = read_grasp(DATASET / "book_2.txt")
        decision = client.send_grasp(slices, 2, period=0.1)
        assert decision.label == "book"
        page.until(lambda d: page.text("grasp") == "2" and page.text("step") == str(len(slices)),
                   "grasp 2's last step shown")
        steps = [int(s["step"]) for s in page.samples(2)]
        assert len(set(steps)) >= 2 and steps == sorted(steps), steps
        assert page.css('#bars .bar[data-class="book"]')
        # Beside the classes, the new object's bar shows the last posterior's P(new).
        last = max((p for p in client.posteriors if p.grasp_id == 2), key=lambda p: p.step)
        page.until(lambda d: page.text("new-bar").split()[-1] == f"{last.new_probability:.3f}",
                   "the new object's bar at grasp 2's last step")
        style = page.css("#new-bar .fill")[0].get_attribute("style")
        width = re.fullmatch(r"width: (\d+(?:\.\d+)?)%;", style)
        assert width and abs(float(width.group(1)) - 100 * last.new_probability) <= 0.005, style
        page.until(lambda d: page.row(2).find_elements(page.By.CSS_SELECTOR, "td")[1].text == "book",
                   "grasp 2's decision in the log")
        # Needs a label exactly when the node asked for one (a passed or novel decision).
        client.spin_for(0.3)
        asked = any(r.grasp_id == 2 for r in client.label_requests)
        assert asked == (decision.passed or decision.novel), (decision, client.label_requests)
        page.until(lambda d: ("needs-label" in page.row(2).get_attribute("class")) == asked,
                   "grasp 2's row marked as the label request says")
        check_joint_names(page)
        # A third grasp ends on the slice of grasps 1-2 with the highest pressure: each patch's
        # heat map spans the lowest to the highest pressure it has seen, that taxel at the hot
        # end.
        sent = read_grasp(DATASET / "book_1.txt") + slices
        highest = {f: max([0.0] + [255.0 - v for _, taxels in sent for v in taxels[k]]) for k, f in enumerate(FINGERS)}
        lowest = {f: min(255.0 - v for _, taxels in sent for v in taxels[k]) for k, f in enumerate(FINGERS)}
        hottest = max(FINGERS, key=highest.get)
        k = FINGERS.index(hottest)
        peak = max(range(len(sent)), key=lambda i: max(255.0 - v for v in sent[i][1][k]))
        third = sent[:peak + 1][-12:]
        client.send_grasp(third, 3, period=0.1)
        page.until(lambda d: page.text("grasp") == "3" and page.text("step") == str(len(third)),
                   "grasp 3's last step shown")
        check_heat_map(page, lowest, highest, hottest, [255.0 - v for v in third[-1][1][k]])
        assert not page.console_errors(), page.console_errors()
    finally:
        client.destroy_node()


HOT = "rgb(127, 29, 29)"  # the hot end of the page's colour map


def scale_text(x):
    """A scale's end as the page's legend writes it: at most one decimal."""
    return f"{round(x, 1):g}"


def check_heat_map(page, lowest, highest, hottest, last):
    """Each patch's legend reads the lowest to the highest pressure it has seen; its taxels sit where the
    iCub profile puts them; on `hottest`, showing pressures `last`, a taxel at its highest is
    drawn at the hot end of the colour map and a taxel below half of it is not."""
    patches = page.d.execute_script("""
        return [...document.querySelectorAll('#taxels .patch')].map((p) => ({
            name: p.dataset.name, scale: p.querySelector('.range').textContent,
            field: !!p.querySelector('.field'),
            cells: [...p.querySelectorAll('.cell')].map((c) => {
                const r = c.getBoundingClientRect();
                return {value: Number(c.dataset.value), colour: getComputedStyle(c).backgroundColor,
                        x: r.left, y: r.top, w: r.width};
            })}));""")
    assert [p["name"] for p in patches] == FINGERS, patches
    for p in patches:
        want = f"{scale_text(lowest[p['name']])}–{scale_text(highest[p['name']])}"
        assert p["scale"] == want, (p["name"], p["scale"], lowest, highest)
        # Laid out as on the fingertip: 12 round taxels, none over another, the tip (taxel 11)
        # leftmost.
        cells = p["cells"]
        assert p["field"] and len(cells) == 12, p
        for i, a in enumerate(cells):
            for b in cells[:i]:
                assert ((a["x"] - b["x"]) ** 2 + (a["y"] - b["y"]) ** 2) ** 0.5 >= a["w"], (p["name"], a, b)
        assert min(c["x"] for c in cells) == cells[11]["x"], cells
    cells = next(p for p in patches if p["name"] == hottest)["cells"]
    assert [c["value"] for c in cells] == last, (cells, last)
    top = highest[hottest]
    assert max(last) == top > 0, (last, top)
    for c in cells:
        if c["value"] == top:
            assert c["colour"] == HOT, c
        elif c["value"] < (lowest[hottest] + top) / 2:
            assert c["colour"] != HOT, c


def check_joint_names(page):
    """Every joint's name is shown whole."""
    names = page.d.execute_script("""
        return [...document.querySelectorAll('#joints .jn')].map((n) => ({
            text: n.textContent, whole: n.scrollWidth <= n.clientWidth && n.getBoundingClientRect().width > 0}));""")
    assert [n["text"] for n in names] == JOINTS, names
    assert all(n["whole"] for n in names), names


def request(port, method, path, body=b"", headers=None):
    """(status, JSON body or None) of one HTTP request to the dashboard."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=WAIT_S)
    try:
        try:
            conn.request(method, path, body=body, headers=dict(headers or {}))
        except (BrokenPipeError, ConnectionResetError):
            pass  # the server answered before reading the whole body: its answer is still there
        res = conn.getresponse()
        data = res.read()
        try:
            return res.status, json.loads(data)
        except ValueError:
            return res.status, None
    finally:
        conn.close()


def first_waiting_grasp(port, token):
    """Reads the event stream until the replay waits for a label; returns that grasp's id."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=WAIT_S)
    try:
        conn.request("GET", "/events?token=" + urllib.parse.quote(token), headers={"Accept": "text/event-stream"})
        res = conn.getresponse()
        assert res.status == 200 and res.getheader("Content-Type", "").startswith("text/event-stream")
        end, event, data = time.time() + WAIT_S, None, []
        while time.time() < end:
            line = res.readline().decode().rstrip("\r\n")
            if line.startswith("event:"):
                event = line[6:].strip()
            elif line.startswith("data:"):
                data.append(line[5:].removeprefix(" "))
            elif line == "":
                msg = json.loads("\n".join(data)) if event == "state" and data else {}
                event, data = None, []
                if (msg.get("board") or {}).get("waiting_for_label") is not None:
                    return msg["board"]["waiting_for_label"]
        raise AssertionError("the replay did not wait for a label")
    finally:
        conn.close()


def test_api_refuses_requests_without_token_from_other_origins_and_malformed(tmp_path, model_dir):
    replay = Replay(tmp_path, model_dir, labels="page", rate="4")
    try:
        port, token = replay.port, replay.token
        same = f"http://127.0.0.1:{port}"
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=WAIT_S)
        try:
            conn.request("GET", "/")
            res = conn.getresponse()
            html = res.read().decode()
            assert res.status == 200 and "stork — labelling station" in html, res.status
            # The page may run only its own inline code and talk only to its server.
            assert "default-src 'none'" in res.getheader("Content-Security-Policy", ""), res.getheaders()
        finally:
            conn.close()
        grasp = first_waiting_grasp(port, token)
        good = json.dumps({"grasp_id": grasp, "label": "book"}).encode()
        js = {"Content-Type": "application/json"}
        auth = dict(js, Authorization=f"Bearer {token}")
        cases = [
            ("no token", "/api/label", good, dict(js, Origin=same), 401, None),
            ("wrong token", "/api/label", good, dict(js, Authorization="Bearer x" + token, Origin=same), 401, None),
            ("forget without token", "/api/forget", b'{"label": "book"}', dict(js, Origin=same), 401, None),
            ("other origin", "/api/label", good, dict(auth, Origin="http://evil.example"), 403, None),
            ("malformed JSON", "/api/label", b'{"grasp_id": ', dict(auth, Origin=same), 400, None),
            ("not JSON", "/api/label", good, dict(auth, Origin=same, **{"Content-Type": "text/plain"}), 415, None),
            ("label of 200 characters", "/api/label",
             json.dumps({"grasp_id": grasp, "label": "x" * 200}).encode(), dict(auth, Origin=same), 400, "invalid_label"),
            ("label with a slash", "/api/label",
             json.dumps({"grasp_id": grasp, "label": "a/b"}).encode(), dict(auth, Origin=same), 400, "invalid_label"),
            # DNS rebinding: another name resolving to loopback, its own origin, the right token.
            ("another host name", "/api/label", good,
             dict(auth, Host=f"evil.example:{port}", Origin=f"http://evil.example:{port}"), 421, "wrong_host"),
            ("cross-site, Origin and Host alike", "/api/label", good,
             dict(auth, Origin=same, **{"Sec-Fetch-Site": "cross-site"}), 403, "cross_origin"),
            ("body over 64 KiB", "/api/label",
             json.dumps({"grasp_id": grasp, "label": "y" * (100 << 10)}).encode(), dict(auth, Origin=same), 413, None),
        ]
        for what, path, body, headers, want, reason in cases:
            status, answer = request(port, "POST", path, body, headers)
            assert status == want, (what, status, answer)
            assert answer is not None and answer.get("success") is False, (what, answer)
            if reason:
                assert answer.get("reason") == reason, (what, answer)
        for what, path in [("events without token", "/events"), ("events with a wrong token", "/events?token=x")]:
            status, _ = request(port, "GET", path)
            assert status == 401, (what, status)
        rebound = {"Host": f"evil.example:{port}"}
        status, answer = request(port, "GET", f"/api/state?token={token}", headers=rebound)
        assert (status, answer and answer.get("reason")) == (421, "wrong_host"), (status, answer)
        assert request(port, "GET", "/", headers=rebound)[0] == 421
        assert request(port, "GET", f"/api/state?token={token}", headers={"Host": f"localhost:{port}"})[0] == 200
        assert not list(model_dir.glob("*.expert")), sorted(os.listdir(model_dir))
        status, answer = request(port, "POST", "/api/label", good, dict(auth, Origin=same))
        assert status == 200 and answer["success"] and answer["created_class"], answer
        assert answer["num_classes"] == 1, answer
        wait_for(lambda: expert_file(model_dir, "book").exists(), what="book's model file")
    finally:
        replay.stop()

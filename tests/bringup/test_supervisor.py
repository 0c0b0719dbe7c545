"""Tests of the bringup's process supervisor with dummy children (python -c ...).

No ROS: the children are tiny Python programs. Every wait is a poll loop with a
deadline on an observable condition (a log line, a pid file, a restart count).
"""

import itertools
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from robovac_bringup.supervisor import ChildSpec, Supervisor

PY = sys.executable


def py(code: str) -> list[str]:
    return [PY, '-c', textwrap.dedent(code)]


def alive(pid: int) -> bool:
    """True while pid is a live (not zombie) process; no psutil."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    state = stat.rsplit(')', 1)[1].split()[0]
    return state not in ('Z', 'X')


def wait_for(cond, timeout=10.0, poll=None, interval=0.005, what='condition'):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if poll is not None:
            poll()
        value = cond()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')


class RecordingSupervisor(Supervisor):
    """Notes the monotonic time of every start."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.starts: dict[str, list[float]] = {}

    def start(self, spec):
        self.starts.setdefault(spec.name, []).append(time.monotonic())
        super().start(spec)


@pytest.fixture
def messages():
    return []


@pytest.fixture
def make_sup(tmp_path, messages):
    made = []

    def make(**kw):
        kw.setdefault('backoff_s', 0.05)
        sup = RecordingSupervisor(dict(os.environ, PYTHONUNBUFFERED='1'), tmp_path / 'logs',
                                  say=messages.append, **kw)
        made.append(sup)
        return sup

    yield make
    for sup in made:            # never leave a child behind, whatever the test did
        sup.stop(timeout_s=1.0)
        for child in sup.children.values():
            if child.proc is not None and child.proc.poll() is None:
                child.proc.kill()
                child.proc.wait(timeout=10)


EXIT_3 = py('import sys; print("started", flush=True); sys.exit(3)')
IGNORE_SIGINT = py('''
    import signal, sys, time
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    print("ready", flush=True)
    time.sleep(120)
''')
IGNORE_SIGINT_SIGTERM = py('''
    import signal, sys, time
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    print("ready", flush=True)
    time.sleep(120)
''')
SLEEPER = py('''
    import time
    print("ready", flush=True)
    time.sleep(120)
''')


def log_text(sup, name):
    path = sup.log_dir / f'{name}.log'
    return path.read_text() if path.exists() else ''


def test_crashing_child_restarts_with_exponential_backoff(make_sup, messages):
    sup = make_sup(backoff_s=0.05, max_backoff_s=10.0, max_restarts=10)
    sup.start(ChildSpec('crasher', EXIT_3, restart=True))
    child = sup.children['crasher']
    detected, scheduled = [], []     # wall time each exit was seen; delay it was given
    want = 4
    deadline = time.monotonic() + 20
    while len(detected) < want and time.monotonic() < deadline:
        seen = len(child.exit_codes)
        sup.poll()
        if len(child.exit_codes) > seen:
            now = time.monotonic()
            detected.append(now)
            scheduled.append(child.next_start - now)
        time.sleep(0.002)
    assert len(detected) == want, f'only {len(detected)} exits seen; {messages}'
    # ... and the restart after the last one.
    wait_for(lambda: len(sup.starts['crasher']) == want + 1, poll=sup.poll,
             what='last restart')

    assert child.exit_codes == [3] * want
    assert child.restarts == want
    assert child.failed is False
    assert sup.fatal is None
    expected = [0.05 * 2 ** k for k in range(want)]          # 0.05, 0.1, 0.2, 0.4
    for got, exp in zip(scheduled, expected):
        assert exp - 0.02 <= got <= exp + 1e-6, (scheduled, expected)
    assert all(b > a for a, b in itertools.pairwise(scheduled)), scheduled
    # The restarts really waited: start k+1 is at least delay k after exit k was seen.
    starts = sup.starts['crasher']
    waited = [s - d for d, s in zip(detected, starts[1:])]
    for got, exp in zip(waited, expected):
        assert got >= exp - 0.02, (waited, expected)
    gaps = [b - a for a, b in itertools.pairwise(starts)]
    assert gaps[-1] > gaps[0] + 0.1, gaps                     # 0.4 s vs 0.05 s of backoff
    assert any('crasher exited with code 3' in m for m in messages), messages
    assert any('restarted crasher (restart 1)' in m for m in messages), messages
    # Each incarnation's output is appended to the same log.
    wait_for(lambda: log_text(sup, 'crasher').count('started') >= want,
             what='log lines')


def test_backoff_is_capped_by_max_backoff(make_sup):
    sup = make_sup(backoff_s=0.05, max_backoff_s=0.1, max_restarts=10)
    sup.start(ChildSpec('crasher', EXIT_3))
    child = sup.children['crasher']
    scheduled = []
    deadline = time.monotonic() + 20
    while len(scheduled) < 4 and time.monotonic() < deadline:
        seen = len(child.exit_codes)
        sup.poll()
        if len(child.exit_codes) > seen:
            scheduled.append(child.next_start - time.monotonic())
        time.sleep(0.002)
    assert len(scheduled) == 4
    assert all(d <= 0.1 + 1e-6 for d in scheduled), scheduled
    assert scheduled[2] >= 0.08 and scheduled[3] >= 0.08, scheduled


def test_max_restarts_gives_up(make_sup, messages):
    sup = make_sup(backoff_s=0.02, max_restarts=2)
    sup.start(ChildSpec('crasher', EXIT_3))
    child = sup.children['crasher']
    wait_for(lambda: child.failed, timeout=20, poll=sup.poll, what='giving up')
    assert child.restarts == 2
    assert child.exit_codes == [3, 3, 3]
    assert len(sup.starts['crasher']) == 3                   # first start + 2 restarts
    assert sup.fatal is None                                 # a restartable node is not fatal
    assert any('crasher died 3 times; giving up' in m for m in messages), messages
    # It stays given up: polling on for well past the next backoff starts nothing.
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        sup.poll()
        time.sleep(0.01)
    assert len(sup.starts['crasher']) == 3
    assert child.proc is None
    assert sup.pids() == {}


def test_non_restartable_child_is_fatal_and_named(make_sup):
    sup = make_sup()
    sup.start(ChildSpec('world', py('import sys; sys.exit(7)'), restart=False))
    sup.start(ChildSpec('imu_driver', SLEEPER))
    wait_for(lambda: sup.fatal, poll=sup.poll, what='fatal')
    assert 'world' in sup.fatal
    assert 'code 7' in sup.fatal
    assert str(sup.log_dir / 'world.log') in sup.fatal
    world = sup.children['world']
    assert world.failed and world.restarts == 0 and world.proc is None
    assert world.exit_codes == [7]
    # Never restarted, however long it is polled past a backoff.
    end = time.monotonic() + 0.2
    while time.monotonic() < end:
        sup.poll()
        time.sleep(0.01)
    assert len(sup.starts['world']) == 1
    assert 'imu_driver' in sup.pids() and 'world' not in sup.pids()


def test_healthy_child_is_left_alone(make_sup, messages):
    sup = make_sup()
    sup.start(ChildSpec('sleeper', SLEEPER))
    wait_for(lambda: 'ready' in log_text(sup, 'sleeper'), what='ready')
    pid = sup.pids()['sleeper']
    for _ in range(20):
        sup.poll()
    assert sup.pids() == {'sleeper': pid}
    assert sup.children['sleeper'].restarts == 0
    assert messages == []


def test_stop_sends_sigint_first(make_sup, messages):
    sup = make_sup()
    sup.start(ChildSpec('polite', py('''
        import time
        try:
            print("ready", flush=True)
            time.sleep(120)
        except KeyboardInterrupt:
            print("got SIGINT", flush=True)
    ''')))
    wait_for(lambda: 'ready' in log_text(sup, 'polite'), what='ready')
    pid = sup.pids()['polite']
    t0 = time.monotonic()
    sup.stop(timeout_s=10.0)
    assert time.monotonic() - t0 < 5.0
    assert not alive(pid)
    assert sup.children['polite'].proc.returncode == 0
    assert 'got SIGINT' in log_text(sup, 'polite')
    assert not any('SIGTERM' in m or 'SIGKILL' in m for m in messages), messages


def test_stop_escalates_to_sigterm_when_sigint_is_ignored(make_sup, messages):
    sup = make_sup()
    sup.start(ChildSpec('stubborn', IGNORE_SIGINT))
    wait_for(lambda: 'ready' in log_text(sup, 'stubborn'), what='ready')
    pid = sup.pids()['stubborn']
    sup.stop(timeout_s=0.3)
    assert not alive(pid)
    assert sup.children['stubborn'].proc.returncode == -signal.SIGTERM
    assert any('SIGTERM' in m and 'stubborn' in m for m in messages), messages
    assert not any('SIGKILL' in m for m in messages), messages
    assert sup.pids() == {}


def test_stop_escalates_to_sigkill_when_sigterm_is_ignored_too(make_sup, messages):
    sup = make_sup()
    sup.start(ChildSpec('deaf', IGNORE_SIGINT_SIGTERM))
    sup.start(ChildSpec('polite', SLEEPER))
    wait_for(lambda: 'ready' in log_text(sup, 'deaf') and 'ready' in log_text(sup, 'polite'),
             what='ready')
    pids = sup.pids()
    sup.stop(timeout_s=0.3)
    for name, pid in pids.items():
        assert not alive(pid), name
    assert sup.children['deaf'].proc.returncode == -signal.SIGKILL
    assert any('SIGKILL' in m and 'deaf' in m for m in messages), messages
    assert sup.pids() == {}


def test_stop_kills_the_childs_whole_process_group(make_sup, tmp_path):
    pidfile = tmp_path / 'grandchild.pid'
    sup = make_sup()
    sup.start(ChildSpec('parent', py(f'''
        import signal, subprocess, sys, time
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        g = subprocess.Popen([sys.executable, "-c",
                              "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); time.sleep(120)"])
        open({str(pidfile)!r} + ".tmp", "w").write(str(g.pid))
        import os; os.rename({str(pidfile)!r} + ".tmp", {str(pidfile)!r})
        time.sleep(120)
    ''')))
    grandchild = int(wait_for(lambda: pidfile.exists() and pidfile.read_text(),
                              what='grandchild pid'))
    assert alive(grandchild)
    parent = sup.pids()['parent']
    assert os.getpgid(grandchild) == parent
    sup.stop(timeout_s=0.3)
    assert not alive(parent)
    wait_for(lambda: not alive(grandchild), timeout=5, what='grandchild gone')


def test_children_run_in_their_own_session(make_sup):
    sup = make_sup()
    sup.start(ChildSpec('a', SLEEPER))
    sup.start(ChildSpec('b', SLEEPER))
    wait_for(lambda: all('ready' in log_text(sup, n) for n in 'ab'), what='ready')
    pids = sup.pids()
    assert set(pids) == {'a', 'b'}
    for pid in pids.values():
        assert os.getsid(pid) != os.getsid(0)
        assert os.getsid(pid) == pid            # session leader
        assert os.getpgid(pid) == pid           # and its own process group
    assert os.getsid(pids['a']) != os.getsid(pids['b'])


def test_child_output_goes_to_its_log(make_sup):
    sup = make_sup()
    sup.start(ChildSpec('talker', py('''
        import sys
        print("hello on stdout")
        print("oops on stderr", file=sys.stderr)
        sys.stdin.read()       # stdin is /dev/null: returns at once
        print("stdin closed")
    '''), restart=False))
    proc = sup.children['talker'].proc
    proc.wait(timeout=30)
    assert proc.returncode == 0
    text = (sup.log_dir / 'talker.log').read_text()
    assert 'hello on stdout' in text
    assert 'oops on stderr' in text
    assert 'stdin closed' in text
    assert not (sup.log_dir / 'other.log').exists()


def test_child_gets_the_supervisors_env(tmp_path, messages):
    sup = Supervisor({**os.environ, 'ROBOVAC_TEST_MARK': 'xyzzy'}, tmp_path / 'logs',
                     say=messages.append)
    sup.start(ChildSpec('env', py('import os; print(os.environ["ROBOVAC_TEST_MARK"])')))
    sup.children['env'].proc.wait(timeout=30)
    assert 'xyzzy' in (tmp_path / 'logs' / 'env.log').read_text()
    sup.stop(timeout_s=1.0)


def test_child_dies_with_the_supervisor_process(tmp_path):
    """PR_SET_PDEATHSIG: a bringup killed with SIGKILL takes its nodes along."""
    pidfile = tmp_path / 'child.pid'
    host = subprocess.Popen([PY, '-c', textwrap.dedent(f'''
        import os, sys, time
        from robovac_bringup.supervisor import ChildSpec, Supervisor
        sup = Supervisor(dict(os.environ), {str(tmp_path / 'logs')!r}, say=lambda s: None)
        sup.start(ChildSpec('orphan', [sys.executable, '-c', 'import time; time.sleep(120)']))
        open({str(pidfile)!r} + '.tmp', 'w').write(str(sup.pids()['orphan']))
        os.rename({str(pidfile)!r} + '.tmp', {str(pidfile)!r})
        time.sleep(120)
    ''')])
    try:
        pid = int(wait_for(lambda: pidfile.exists() and pidfile.read_text(), timeout=30,
                           what='child pid'))
        assert alive(pid)
        host.kill()
        host.wait(timeout=10)
        wait_for(lambda: not alive(pid), timeout=10, what='orphan to die with its parent')
    finally:
        host.kill()
        host.wait(timeout=10)
        if pidfile.exists():
            try:
                os.kill(int(pidfile.read_text()), signal.SIGKILL)
            except ProcessLookupError:
                pass

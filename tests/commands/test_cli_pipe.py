"""A reader that closes the pipe early (``hydrahil ... | head``) ends the command quietly."""
import subprocess
import sys

#: Starts ``hydrahil analyze LOG`` with its stdout already closed by the reader.
CLOSED_READER = """
import subprocess, sys
p = subprocess.Popen([sys.executable, "-m", "hydrahil", "analyze", sys.argv[1]],
                     stdout=subprocess.PIPE, stderr=subprocess.PIPE)
p.stdout.close()
err = p.stderr.read().decode()
print(p.wait(), repr(err))
"""


def test_output_into_a_closed_pipe_exits_141_without_a_traceback(tmp_path):
    log = tmp_path / "run.log"
    done = subprocess.run([sys.executable, "-m", "hydrahil", "demo", "--clock", "virtual", "--duration", "0.3",
                           "--plot", "none", "--log", str(log)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    out = subprocess.run([sys.executable, "-c", CLOSED_READER, str(log)], capture_output=True, text=True,
                         timeout=300)
    code, err = out.stdout.split(" ", 1)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert int(code) == 141, (code, err)

"""A maker's CiA 406 encoder file on either side of the bus (``--encoder-eds``).

No public maker's file of a linear encoder with PDO-mappable position and speed exists:
the kacanopen CiA 406 template is refused, and a maker-style file made in the test from
the shipped one (another vendor and product, a 5 um measuring step, cp1252) is emulated
and driven by hydrahil's master from the same file.
"""
from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import replace

import pytest
from real_files import real_files

from hydrahil.devices.eds import eds_path
from hydrahil.errors import EdsError
from hydrahil.lockstep_run import run_canopen
from hydrahil.metrics.report import tracking_summary
from hydrahil.run_spec import LinkSpec, RunSpec

SPEC = RunSpec(device="cia408", clock="virtual", duration_s=1.0, reference="step:0.1", link=LinkSpec(1_000_000))


def maker_encoder_eds(tmp_path, measuring_step_nm: int = 5000):
    """The shipped encoder's EDS as a maker's: vendor 0x0000ABCD, product 0x4060, the measuring step given."""
    text = eds_path("cia406_encoder").read_text()
    text = text.replace("VendorNumber=0x00000000", "VendorNumber=0x0000ABCD")
    text = text.replace("ProductNumber=0x00000406", "ProductNumber=0x00004060")
    text = re.sub(r"(\[6005sub1\][^\[]*?DefaultValue=)\d+", rf"\g<1>{measuring_step_nm}", text)
    text = re.sub(r"(\[1018sub1\][^\[]*?DefaultValue=)0x00000000", r"\g<1>0x0000ABCD", text)
    text = re.sub(r"(\[1018sub2\][^\[]*?DefaultValue=)0x00000406", r"\g<1>0x00004060", text)
    path = tmp_path / "ACME_LIN406.eds"
    path.write_text(text, encoding="cp1252")
    return path


def test_a_makers_encoder_is_emulated_and_read_by_the_master_from_its_own_file(tmp_path):
    path = maker_encoder_eds(tmp_path)
    run = run_canopen(replace(SPEC, encoder_eds=str(path)))
    master, encoder = run.master, run.devices["encoder"]
    assert master.fault is None and master.steps > 900, master.summary()
    assert encoder.value(0x6005, 1) == 5000 and encoder.value(0x1018, 1) == 0xABCD
    assert encoder.counts["sdo_aborts"] == 0
    assert abs(tracking_summary(master, 1.0)["final_error"]) < 2e-3      # 5 um steps still put the piston at 0.1 m


def test_the_template_without_pdo_mappable_position_is_refused_in_one_line():
    (template,) = [p for p in real_files("eds", ".eds") if p.name == "kacanopen_cia406_sample.eds"]
    with pytest.raises(EdsError, match=r"cannot be emulated as a CiA 406 encoder: it has 0x6004 \(position value\) "
                                       r"not PDO-mappable; 0x6030 sub 1 \(speed value\) not PDO-mappable"):
        run_canopen(replace(SPEC, encoder_eds=str(template)))
    done = subprocess.run([sys.executable, "-m", "hydrahil", "plant", "--device", "cia402", "--encoder-eds",
                           str(template), "-i", "virtual", "--duration", "0.2", "--quiet"],
                          capture_output=True, text=True, timeout=120)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 1 and len(lines) == 1 and lines[0].startswith("error: "), done.stderr
    assert "CiA 406 encoder" in lines[0] and "Traceback" not in done.stderr

"""spinrig against its Python peers on the same work, side by side, interleaved, medians.

    benches/peers/run.sh            (makes benches/peers/.venv with the peers, then runs this)

Rows:
- Campbell diagram, per speed: ROSS `run_campbell` on the prototype's rotor (the shaft and
  lumped rings of tests/fixtures/independent_recording.py, meshed as the config asks; each
  support one bearing element of the ball and O-ring stiffnesses in series, tabulated over
  frequency), ROSS's default sparse solver, one BLAS thread,
  against `spinrig predict` whole process: the cost of a speed is the difference between 1001
  and 101 speeds (the config's `analysis.campbell_speeds`) over 900, so the model's build and the
  rest of `predict` cancel out.
- Free-free modes, whole process: ROSS `run_modal` of the free rotor (every mode, dense)
  against `spinrig predict --config rig-configs/free-free.toml`.
- The hammer session `recordings/hammer-collocated.mcap`: a Python peer (the `mcap` reader,
  protobuf, numpy's FFT and scipy's peak finder; the config's trigger, windows, band and
  coherence limit) whole process and timed in its process, against `spinrig replay --json`
  whole process; and the decode rate in samples a second (the time rows give seconds per
  sample), spinrig's from its whole process, so a lower bound.
- A 20.5 s run-up at 51.2 kHz (made by `spinrig simulate`): the Python peer's decode alone, in
  process, against `spinrig replay --json` whole process with the run-up analysis.

Each row runs its two sides in turn, ROUNDS times, and prints the medians and their ratio.
"""
import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SPINRIG = ROOT / "target" / "release" / "spinrig"
sys.path.insert(0, str(ROOT / "tests" / "fixtures"))


def fixture_args():
    return argparse.Namespace(nuisance=0.0, added_mass_g=0.0, added_mass_mm=60.0,
                              added_inertia_kg_m2=0.0, active_part_modulus_scale=1.0)


def ross_supported(cfg):
    """The prototype's supported rotor in ROSS, meshed as spinrig meshes it (the config's
    `max_element_length_mm`), each support one bearing element whose stiffness and damping
    follow the frequency: the ball contact in series with the O-rings' Maxwell-Wiechert
    stiffness, tabulated to 20 kHz (spinrig holds the same O-rings as internal states)."""
    import numpy as np
    import ross as rs
    import independent_recording as ir

    ir.MAX_ELEMENT_MM = cfg.get("mesh", {}).get("max_element_length_mm", 1.0)
    model = ir.Model(cfg, fixture_args(), np.random.default_rng(1))
    freqs = np.linspace(1.0, 2 * math.pi * 20000.0, 41)
    bearings = []
    for s in cfg["supports"]:
        k = [1.0 / (1.0 / s["ball_stiffness_n_m"]
                    + 1.0 / (s.get("orings", 1) * ir.maxwell_wiechert(s["maxwell_wiechert"], w)))
             for w in freqs]
        bearings.append(rs.BearingElement(n=model.node_of(s["position_mm"]),
                                          kxx=[x.real for x in k],
                                          cxx=[x.imag / w for x, w in zip(k, freqs)],
                                          frequency=freqs))
    return rs.Rotor(model.shaft, model.disks, bearings)


def timed(f):
    t = time.perf_counter()
    out = f()
    return time.perf_counter() - t, out


def spinrig(*args):
    def run():
        subprocess.run([str(SPINRIG), *args], check=True, stdout=subprocess.DEVNULL)
    return timed(run)[0]


def campbell(rounds):
    import numpy as np
    cfg = tomllib.loads((ROOT / "rig-configs" / "etc-prototype.toml").read_text())
    rotor = ross_supported(cfg)
    top = cfg["rig"]["max_speed_rpm"] * 5 / 3 * math.pi / 30
    text = (ROOT / "rig-configs" / "etc-prototype.toml").read_text()
    configs = {}
    for n in (101, 1001):
        path = Path(tempfile.mkdtemp()) / f"campbell-{n}.toml"
        path.write_text(text.replace("campbell_speeds = 121", f"campbell_speeds = {n}"))
        configs[n] = str(path)
    ross, ours = [], []
    # ROSS's first solve sets up its bearings' interpolation; the rounds time the speeds after
    rotor.run_campbell(np.linspace(0, top, 2), frequencies=12)
    for _ in range(rounds):
        n = 4
        t, _ = timed(lambda: rotor.run_campbell(np.linspace(0, top, n), frequencies=12))
        ross.append(t / n)
        t101 = spinrig("predict", "--json", "--config", configs[101])
        t1001 = spinrig("predict", "--json", "--config", configs[1001])
        ours.append((t1001 - t101) / 900)
    return {
        "row": "Campbell diagram, per speed",
        "peer": f"ROSS run_campbell ({rotor.ndof} DOF), one BLAS thread",
        "peer_s": statistics.median(ross),
        "spinrig": "predict, marginal cost of a speed (1001 - 101 speeds) / 900",
        "spinrig_s": statistics.median(ours),
    }


def free_free(rounds):
    ross, ours = [], []
    script = (
        "import sys, tomllib, numpy as np; sys.path.insert(0, %r);"
        "import independent_recording as ir, ross as rs;"
        "import argparse;"
        "cfg = tomllib.loads(open(%r).read());"
        "ir.MAX_ELEMENT_MM = cfg.get('mesh', {}).get('max_element_length_mm', 1.0);"
        "a = argparse.Namespace(nuisance=0.0, added_mass_g=0.0, added_mass_mm=60.0,"
        " added_inertia_kg_m2=0.0, active_part_modulus_scale=1.0);"
        "m = ir.Model(cfg, a, np.random.default_rng(1));"
        "r = rs.Rotor(m.shaft, m.disks);"
        "r.run_modal(0, num_modes=r.ndof, sparse=False)"
    ) % (str(ROOT / "tests" / "fixtures"), str(ROOT / "rig-configs" / "free-free.toml"))
    for _ in range(rounds):
        t, _ = timed(lambda: subprocess.run([sys.executable, "-c", script], check=True))
        ross.append(t)
        ours.append(spinrig("predict", "--json", "--config", str(ROOT / "rig-configs" / "free-free.toml")))
    return {
        "row": "free-free modes, whole process",
        "peer": "ROSS run_modal, dense, every mode",
        "peer_s": statistics.median(ross),
        "spinrig": "predict --config rig-configs/free-free.toml",
        "spinrig_s": statistics.median(ours),
    }


HAMMER_PEER = r"""
import sys, time, tomllib
import numpy as np
import scipy.signal
from mcap.reader import make_reader
sys.path.insert(0, ROOT_FIXTURES)
import independent_recording as ir

def decode(path):
    _, cls = ir.sample_block_class()
    chans, n = {}, 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            if not channel.topic.startswith("/daq/"):
                continue
            b = cls.FromString(message.data)
            chans.setdefault(b.channel, []).append(np.asarray(b.samples, dtype=np.float64))
            n += len(b.samples)
    return {k: np.concatenate(v) for k, v in chans.items()}, n

def frf(chans, cfg):
    # the config's hammer processing: threshold trigger, records with pretrigger, a force
    # window and an exponential window on both, H1 and coherence over the hits, the peaks of
    # |H1| in the band where the coherence holds
    h = cfg["processing"]["hammer"]
    fs = cfg["daq"]["sample_rate_hz"]
    roles = {c["role"]: c["name"] for c in cfg["channels"]}
    force, accel = chans[roles["force"]], chans[roles["response"]]
    n, pre = h["record_samples"], h["pretrigger_samples"]
    t = np.arange(n) / fs
    exp = np.exp(-t / h["exponential_tau_s"])
    fw = np.zeros(n)
    fw[: pre + int(h["force_window_ms"] * 1e-3 * fs)] = 1.0
    above = np.flatnonzero((force[1:] >= h["trigger_level_n"]) & (force[:-1] < h["trigger_level_n"])) + 1
    starts, last = [], -n
    for i in above:
        if i - last >= n and i - pre >= 0 and i - pre + n <= len(force):
            starts.append(i - pre)
            last = i
    F = np.array([np.fft.rfft(force[s:s + n] * fw * exp) for s in starts])
    X = np.array([np.fft.rfft(accel[s:s + n] * exp) for s in starts])
    gff = np.sum(np.abs(F) ** 2, axis=0)
    gxx = np.sum(np.abs(X) ** 2, axis=0)
    gfx = np.sum(np.conj(F) * X, axis=0)
    h1 = gfx / gff
    coh = np.abs(gfx) ** 2 / (gff * gxx)
    f = np.fft.rfftfreq(n, 1 / fs)
    band = (f >= h["band_hz"][0]) & (f <= h["band_hz"][1]) & (coh >= h["min_coherence"])
    peaks, _ = scipy.signal.find_peaks(np.where(band, np.abs(h1), 0.0), prominence=np.abs(h1[band]).max() * 0.05)
    return len(starts), f[peaks]

path, cfg_path = sys.argv[1], sys.argv[2]
cfg = tomllib.loads(open(cfg_path).read())
t = time.perf_counter()
chans, n = decode(path)
t_decode = time.perf_counter() - t
hits = 0
if sys.argv[3:] != ["decode"]:
    hits, peaks = frf(chans, cfg)
t_all = time.perf_counter() - t
print(f"{t_decode} {t_all} {n} {hits}")
"""


def hammer_rows(rounds):
    """The hammer session: the Python peer whole process and in process (decode, H1,
    coherence, peaks), against `spinrig replay --json` whole process; and decoding alone."""
    rec = str(ROOT / "recordings" / "hammer-collocated.mcap")
    cfg = str(ROOT / "rig-configs" / "free-free.toml")
    script = HAMMER_PEER.replace("ROOT_FIXTURES", repr(str(ROOT / "tests" / "fixtures")))
    whole, inproc, decode_rate, ours, ours_work = [], [], [], [], []
    for _ in range(rounds):
        t, out = timed(lambda: subprocess.run([sys.executable, "-c", script, rec, cfg], check=True,
                                              capture_output=True, text=True))
        t_decode, t_all, n, _hits = out.stdout.split()
        whole.append(t)
        inproc.append(float(t_all))
        decode_rate.append(int(n) / float(t_decode))
        ours.append(spinrig("replay", "--json", rec))
        r = json.loads(subprocess.run([str(SPINRIG), "replay", "--json", rec], check=True,
                                      capture_output=True, text=True).stdout)
        ours_work.append(r["wall_time_s"] - r["setup_s"])
    j = json.loads(subprocess.run([str(SPINRIG), "replay", "--json", rec], check=True,
                                  capture_output=True, text=True).stdout)
    samples = sum(c["samples"] for c in j["channels"].values())
    ours_rate = samples / statistics.median(ours)
    return [
        {"row": "hammer session, whole process", "peer": "Python mcap + numpy/scipy H1, coherence, peaks",
         "peer_s": statistics.median(whole), "spinrig": "replay --json hammer-collocated.mcap",
         "spinrig_s": statistics.median(ours)},
        {"row": "hammer FRF work, in process", "peer": "the same, timed inside the process",
         "peer_s": statistics.median(inproc),
         "spinrig": "replay --json: wall_time_s less setup_s (reading, checks, H1/H2/Hv, "
                    "coherence, modal fit, comparison)",
         "spinrig_s": statistics.median(ours_work)},
        {"row": "decode, s per M samples", "peer": "Python mcap + protobuf, in process "
         f"({statistics.median(decode_rate) / 1e6:.1f} M samples/s)",
         "peer_s": 1e6 / statistics.median(decode_rate),
         "spinrig": f"replay --json whole process, a lower bound ({ours_rate / 1e6:.1f} M samples/s)",
         "spinrig_s": 1e6 / ours_rate},
    ]


def runup_row(rounds):
    """The 20.5 s run-up to 60 krpm (tacho and case accelerometer at 51.2 kHz, made by
    `spinrig simulate`): the Python peer's decode alone, in process (any analysis in Python
    would come on top), against `spinrig replay --json` whole process with the full run-up
    analysis (model set-up, speed, waterfall, orders, critical speeds, balance, checks)."""
    out = Path(tempfile.mkdtemp()) / "runup.mcap"
    subprocess.run([str(SPINRIG), "simulate", "--set",
                    "simulator.runup.profile=[{ramp_to_rpm=60000.0,rate_rad_s2=314.16},{hold_s=0.5}]",
                    "-o", str(out)], check=True, capture_output=True)
    cfg = str(ROOT / "rig-configs" / "etc-prototype.toml")
    script = HAMMER_PEER.replace("ROOT_FIXTURES", repr(str(ROOT / "tests" / "fixtures")))
    peer, ours = [], []
    for _ in range(rounds):
        res = subprocess.run([sys.executable, "-c", script, str(out), cfg, "decode"],
                             check=True, capture_output=True, text=True)
        peer.append(float(res.stdout.split()[0]))
        ours.append(spinrig("replay", "--json", str(out)))
    return {"row": "run-up replay, 20.5 s at 51.2 kHz",
            "peer": "Python mcap + protobuf decode alone, in process",
            "peer_s": statistics.median(peer),
            "spinrig": "replay --json whole process, with the run-up analysis",
            "spinrig_s": statistics.median(ours)}


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    rows = [campbell(a.rounds), free_free(a.rounds), *hammer_rows(a.rounds),
            runup_row(a.rounds)]
    for r in rows:
        r["ratio"] = r["peer_s"] / r["spinrig_s"]
    if a.json:
        print(json.dumps(rows, indent=2))
        return
    uname = os.uname()
    print(f"{time.strftime('%Y-%m-%d')} on {uname.nodename} ({os.cpu_count()} cores, "
          f"{uname.machine}), medians of {a.rounds} interleaved rounds")
    print(f"{'work':<34} {'peer':>12} {'spinrig':>12} {'ratio':>9}")
    for r in rows:
        print(f"{r['row']:<34} {r['peer_s']:>10.4f} s {r['spinrig_s']:>10.6f} s {r['ratio']:>8.1f}x")
        print(f"    peer: {r['peer']}; spinrig: {r['spinrig']}")


if __name__ == "__main__":
    main()

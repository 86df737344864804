"""Where a cavity rollout's time goes, per compiled XLA operation and per source function.

    python examples/profile_ops.py [--method default|pysph] [--nx 50] [--steps 500] [--top 20]
        [--gradient]

Traces one ``simulate`` call of ``--steps`` steps (after 1000 spin-up steps and a warm-up
call; the list sized as ``studies.scaling.with_room``, float32) with ``jax.profiler``,
then sums each compiled operation's time from the trace and prints the costliest, with
their output shapes and what their fused computations hold, and the time per source
function (the innermost sph_jax frame of each operation's metadata). The profiler's own
cost inflates every operation, so read the shares, not the milliseconds. This is how the
momentum stage's fused gather was found (``docs/performance.md``, "The momentum stage's
gather from memory"). ``--gradient``: the reverse-mode gradient of a centreline error through
the rollout instead (``checkpoint="adjoint"``, every ``Params`` leaf).
"""

import argparse
import collections
import glob
import gzip
import json
import re
import tempfile

import jax

from sph_jax.studies.bench_pysph import PYSPH_METHOD

METHODS = {"default": {}, "pysph": PYSPH_METHOD}


def _frames(hlo):
    """stack_frame_id -> innermost (file, function) of the compiled module's metadata."""
    def section(name):
        part = hlo.split("\n" + name + "\n")
        return part[1].split("\n\n")[0].splitlines() if len(part) > 1 else []
    files = {int(s.split()[0]): s.split()[1].strip('"').split("/")[-1]
             for s in section("FileNames")}
    funcs = {int(s.split()[0]): s.split()[1].strip('"') for s in section("FunctionNames")}
    locs = {}
    for s in section("FileLocations"):
        m = re.match(r"(\d+) \{file_name_id=(\d+) function_name_id=(\d+)", s)
        locs[int(m[1])] = (files[int(m[2])], funcs.get(int(m[3]), "?"))
    frames = {}
    for s in section("StackFrames"):
        m = re.match(r"(\d+) \{file_location_id=(\d+)", s)
        frames[int(m[1])] = locs[int(m[2])]
    return frames


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", choices=sorted(METHODS), default="default")
    ap.add_argument("--nx", type=int, default=50)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--top", type=int, default=20)
    ap.add_argument("--gradient", action="store_true")
    a = ap.parse_args()
    import sph_jax
    from sph_jax.analysis.observables import centreline_error, ghia_reference
    from sph_jax.cases import cavity
    from sph_jax.studies.scaling import with_room

    scene, state, params = cavity.setup(re=100.0, nx=a.nx, **METHODS[a.method])
    scene = with_room(scene, state)
    state, _ = sph_jax.simulate(scene, state, params, 1000)
    if a.gradient:
        ref = ghia_reference(100)

        def loss(p, s):
            final, _ = sph_jax.simulate(scene, s, p, a.steps, checkpoint="adjoint")
            return centreline_error(scene, final, p, ref)
        run = jax.jit(jax.grad(loss))
    else:
        run = jax.jit(lambda p, s: sph_jax.simulate(scene, s, p, a.steps)[0])
    jax.block_until_ready(run(params, state))
    with tempfile.TemporaryDirectory() as tmp:
        with jax.profiler.trace(tmp, create_perfetto_trace=True):
            jax.block_until_ready(run(params, state))
        trace = json.load(gzip.open(glob.glob(f"{tmp}/**/*.trace.json.gz", recursive=True)[0]))
    events = trace["traceEvents"] if isinstance(trace, dict) else trace
    hlo = run.lower(params, state).compile().as_text()
    ops = {m[1]: m[2] for m in re.finditer(r"^\s*%([\w.\-]+) = (.*)$", hlo, re.M)}
    bodies = {m[1]: m[2] for m in re.finditer(r"^%([\w.\-]+) .*?\{\n(.*?)\n\}", hlo, re.M | re.S)}
    frames = _frames(hlo)
    per_op, per_fn = collections.Counter(), collections.Counter()
    for e in events:
        if e.get("ph") == "X" and e["name"] in ops:
            per_op[e["name"]] += e.get("dur", 0) / 1e3
            sf = re.search(r"stack_frame_id=(\d+)", ops[e["name"]])
            per_fn[frames.get(int(sf[1]), ("?", "?")) if sf else ("?", "?")] += \
                e.get("dur", 0) / 1e3
    total = sum(per_op.values())
    print(f"{a.method}{', gradient' if a.gradient else ''}, nx = {a.nx}, {scene.n} particles, "
          f"{a.steps} steps: "
          f"{total:.0f} ms in compiled operations (profiled)")
    for name, ms in per_op.most_common(a.top):
        line = ops[name]
        calls = re.search(r"calls=%([\w.\-]+)", line)
        held = collections.Counter(re.findall(r"= \S+ ([\w\-]+)\(", bodies.get(
            calls[1], ""))) if calls else collections.Counter()
        print(f"{100 * ms / total:5.1f} %  {name:32s} {line.split(' ')[0]:24s} "
              f"{dict(held.most_common(5))}")
    print("per source function:")
    for (file, fn), ms in per_fn.most_common(a.top):
        print(f"{100 * ms / total:5.1f} %  {file}:{fn}")


if __name__ == "__main__":
    main()

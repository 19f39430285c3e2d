"""The instruction mix of one step of `step_count` (docs/performance.md, the switch step's
fourth pass): the instructions executed per step by kind, from two callgrind profiles (10,000
and 20,000 steps; their difference over 10,000 is one step, as in `step_count.rs`'s header),
each executed instruction joined with its mnemonic in `objdump -d`. The kinds are plain
mnemonic prefixes (a rough classification, not a model of the CPU). Instructions in other
objects (libc's `memcpy`) are counted as one kind.

    cargo build --release -p pwlctl-core --example step_count
    B=target/release/examples/step_count
    for n in 10000 20000; do
      valgrind --tool=callgrind --dump-instr=yes --compress-pos=no --compress-strings=no \
        --callgrind-out-file=/tmp/mix-$n.out $B switch $n
    done
    python3 crates/core/examples/instruction_mix.py /tmp/mix-10000.out /tmp/mix-20000.out $B [v]

A fourth argument also prints the 45 most executed mnemonics.
"""
import sys, re, subprocess, collections
cga, cgb, binary = sys.argv[1], sys.argv[2], sys.argv[3]
steps = 10000
dis = {}
for line in subprocess.run(["objdump", "-d", "--no-show-raw-insn", binary], capture_output=True, text=True).stdout.splitlines():
    m = re.match(r"\s+([0-9a-f]+):\s+(\S+)\s*(.*)", line)
    if m:
        dis[int(m.group(1), 16)] = (m.group(2), m.group(3))
def load(cg):
    counts = collections.Counter()
    obj_ok = True
    inside_call = False
    for line in open(cg):
        if line.startswith("ob="):
            obj_ok = line.strip().endswith("step_count")
            continue
        if line.startswith("calls="):
            inside_call = True
            continue
        m = re.match(r"^(0x[0-9a-f]+)\s+\d+\s+(\d+)", line)
        if m:
            if inside_call:  # the line after calls= is the call's inclusive cost
                inside_call = False
                continue
            a, n = int(m.group(1), 16), int(m.group(2))
            if not obj_ok:
                counts[-1] += n
            elif a in dis:
                counts[a] += n
    return counts
ca, cb = load(cga), load(cgb)
counts = collections.Counter({a: cb[a] - ca.get(a, 0) for a in cb})
cls = collections.Counter()
def klass(mn, ops):
    if mn.startswith('v') and not mn.startswith('vzeroupper'): mn = mn[1:]
    if mn.startswith('blendv'): return 'fp logic/shuffle/select'
    if mn.startswith(("mulsd", "mulpd", "mulss", "mulps")): return "fp mul"
    if mn.startswith(("addsd", "addpd", "subsd", "subpd", "addss", "subss", "addps", "subps")): return "fp add/sub"
    if mn.startswith(("divsd", "divpd", "divss", "sqrtsd", "sqrtss")): return "fp div/sqrt"
    if mn.startswith(("ucomis", "comis", "cmpsd", "cmppd", "cmpltsd", "cmplesd", "cmpnlesd", "cmpunordsd", "cmpeqsd", "cmpnltsd", "cmpltpd", "cmplepd", "cmpnlepd")) or mn.startswith("cmp") and ("xmm" in ops) : return "fp compare"
    if mn.startswith(("andpd", "andnpd", "orpd", "xorpd", "andps", "orps", "xorps", "andnps", "blendv", "maxsd", "minsd", "unpck", "shufpd", "blendvpd", "movddup", "permpd", "broadcast", "movhlps", "movlhps", "movddup")): return "fp logic/shuffle/select"
    if mn.startswith("j") and mn != "jmp": return "cond branch"
    if mn in ("jmp", "call", "ret") or mn.startswith(("call", "jmp")): return "jmp/call/ret"
    if mn.startswith(("push", "pop")): return "push/pop"
    if mn.startswith("mov") or mn.startswith("lea"):
        if "(" in ops:
            # store if destination (last operand) is memory
            dst = ops.split(",")[-1]
            return "store" if "(" in dst else "load"
        return "reg move"
    return "int/other"
for a, n in counts.items():
    if a == -1:
        cls["other objects (libc memcpy)"] += n
        continue
    mn, ops = dis[a]
    cls[klass(mn, ops)] += n
tot = sum(cls.values())
for k, v in sorted(cls.items(), key=lambda kv: -kv[1]):
    print(f"{k:28s} {v/steps:8.1f}")
print(f"{'total':28s} {tot/steps:8.1f}")
if len(sys.argv) > 4:
    mns = collections.Counter()
    for a, n in counts.items():
        if a != -1:
            mns[dis[a][0]] += n
    print(" ".join(f"{k}:{v/steps:.1f}" for k, v in mns.most_common(45)))

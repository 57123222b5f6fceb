import json, sys
d = json.load(open(sys.argv[1] if len(sys.argv) > 1 else "/tmp/k6tilt/last_sweep.json"))
print("sets:", d["sets"])
for n, r in sorted(d["res"].items()):
    print(n.replace("_Nexus5", "").ljust(28), " ".join("%5.2f/%4.2f" % (x["error"], x["tilt"]) for x in r))

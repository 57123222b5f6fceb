import json, sys
import numpy as np
d = json.load(open(sys.argv[1]))
print("sets:", d["sets"])
modes = ["AR", "BackPocket", "FrontPocket", "Phoning", "Swinging", "Texting"]
for area in ("NoDist", "_Dist"):
    for m in modes:
        ns = [n for n in d["res"] if area in n and n.endswith(m)]
        print((area.strip("_") + " " + m).ljust(20), " ".join("%5.2f/%4.2f" % (np.mean([d["res"][n][i]["error"] for n in ns]), np.mean([d["res"][n][i]["tilt"] for n in ns])) for i in range(len(d["sets"]))))

import numpy as np, sys
rows=[]
for f in sys.argv[1:]:
    for l in open(f):
        if l.startswith("OFFSET"):
            rows.append([float(x) for x in l.split()[1:]])
a=np.array(rows); p,ta,tl,pa,pl,s3,s6,geo=a.T[:8]
td=np.hypot(ta,tl); pd=np.hypot(pa,pl)
print(f"{len(a)} gated steps; in sight 3 m {s3.mean():.1%}, 6 m {s6.mean():.1%}; true dist median {np.median(td):.2f} q {np.percentile(td,[25,75])}; pred dist median {np.median(pd):.2f}")
for name,m in [("all",np.ones(len(a),bool)),("sight3",s3>0),("not sight6",s6==0),("sight3 p>=0.5",(s3>0)&(p>=0.5)),("sight3 p<0.5",(s3>0)&(p<0.5))]:
    e=np.hypot(pa-ta,pl-tl)[m]
    rel=e/np.maximum(td[m],0.3)
    print(f"{name:16s} n={m.sum():6d} err med {np.median(e):.2f} m, rel err med {np.median(rel):.2f}, true d med {np.median(td[m]):.2f}, pred d med {np.median(pd[m]):.2f}, corr(ta,pa) {np.corrcoef(ta[m],pa[m])[0,1]:.2f}, corr(tl,pl) {np.corrcoef(tl[m],pl[m])[0,1]:.2f}")
# by true distance bins within sight3
for lo,hi in [(0,1),(1,2),(2,3),(3,4.5),(4.5,99)]:
    m=(td>=lo)&(td<hi)
    print(f"true {lo}-{hi} m: n={m.sum()} sight3 {s3[m].mean():.0%}, pred dist med {np.median(pd[m]):.2f}, bearing err med {np.degrees(np.median(np.abs(np.arctan2(np.sin(np.arctan2(pl,pa)-np.arctan2(tl,ta)),np.cos(np.arctan2(pl,pa)-np.arctan2(tl,ta))))[m])):.0f} deg")
if a.shape[1] > 8:
    hd = a[:,8]
    print("--- by heading off the goal view (all gated steps)")
    for lo,hi in [(0,30),(30,60),(60,90),(90,180)]:
        m=(hd>=lo)&(hd<hi)
        for nm,mm in [("any",m),("sight3",m&(s3>0))]:
            e=np.hypot(pa-ta,pl-tl)[mm]
            if mm.sum()<10: continue
            print(f"heading {lo}-{hi} {nm:7s} n={mm.sum():5d} err med {np.median(e):.2f}, true d {np.median(td[mm]):.2f}, pred d {np.median(pd[mm]):.2f}, corr a {np.corrcoef(ta[mm],pa[mm])[0,1]:.2f} l {np.corrcoef(tl[mm],pl[mm])[0,1]:.2f}")

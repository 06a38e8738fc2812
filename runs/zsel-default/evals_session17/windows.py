import csv,sys
path=sys.argv[1]; start=int(sys.argv[2]); w=int(sys.argv[3]) if len(sys.argv)>3 else 200000
rows=[r for r in csv.DictReader(open(path)) if int(r['env_steps'])>start]
g={}
for r in rows:
    k=(int(r['env_steps'])-start-1)//w
    g.setdefault(k,[]).append(r)
for k in sorted(g):
    rs=g[k]; m=lambda c: sum(float(r[c]) for r in rs)/len(rs)
    print(f"{(start+k*w)/1e6:.2f}-{(start+(k+1)*w)/1e6:.2f}M  success {m('success'):.3f}  spl {m('spl'):.3f}  len {m('episode_length'):.0f}  entropy {m('entropy'):.2f}  rows {len(rs)}")

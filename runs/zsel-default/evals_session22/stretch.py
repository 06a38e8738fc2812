import numpy as np, sys
from collections import defaultdict
stem=sys.argv[1]
r=np.genfromtxt(stem+'_steps.csv',delimiter=',',names=True,dtype=None,encoding=None)
e=np.genfromtxt(stem+'_episodes.csv',delimiter=',',names=True,dtype=None,encoding=None)
eps=defaultdict(list)
for i,row in enumerate(r): eps[(row['difficulty'],row['episode'])].append(i)
info={(x['difficulty'],x['episode']):x for x in e}
res=defaultdict(list)
for k,idx in eps.items():
    rr=r[idx]; x=info[k]
    ins=np.nonzero(rr['inside'])[0]
    if len(ins)==0: continue
    f=ins[0]; j=f
    while j<len(rr) and rr['inside'][j]: j+=1
    s=rr[f:j]
    faced=s['heading_off_deg']<=30
    stopped_here = (rr['action'][f:j]==0).any()
    res[k[0]].append((len(s), faced.any(), s['reach'][faced].max() if faced.any() else -1, stopped_here, s['distance'].min(), x['success']))
for d,v in res.items():
    v=np.array(v,dtype=float)
    print(d,'arrivals',len(v),'stretch len med',np.median(v[:,0]),'faced<=30 share %.2f'%v[:,1].mean(),
      'stopped in first stretch %.2f'%v[:,3].mean(),
      'faced & max p>=0.85 %.2f'%((v[:,2]>=0.85).mean()), 'faced & max p 0.5-0.85 %.2f'%(((v[:,2]>=0.5)&(v[:,2]<0.85)).mean()),
      'min dist in stretch med %.2f'%np.median(v[:,4]))

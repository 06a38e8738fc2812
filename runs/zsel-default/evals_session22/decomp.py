import numpy as np, sys
from collections import defaultdict
stem=sys.argv[1]
r=np.genfromtxt(stem+'_steps.csv',delimiter=',',names=True,dtype=None,encoding=None)
e=np.genfromtxt(stem+'_episodes.csv',delimiter=',',names=True,dtype=None,encoding=None)
eps=defaultdict(list)
for i,row in enumerate(r): eps[(row['difficulty'],row['episode'])].append(i)
info={(x['difficulty'],x['episode']):x for x in e}
for d in ['easy','medium','hard']:
    loss=defaultdict(float); n=0
    for k,idx in eps.items():
        if k[0]!=d: continue
        n+=1
        x=info[k]; rr=r[idx]
        ins=np.nonzero(rr['inside'])[0]
        if len(ins)==0: continue
        f=ins[0]; p=rr['path'][f]; l=x['start_distance']
        sf=l/max(p,l)
        pa=rr['path'][-1]-p
        if not x['success']:
            kind='fail_limit' if x['steps']>=1000 else 'fail_stop'
        else:
            kind='succ_after<1' if pa<1 else ('succ_after1-4' if pa<4 else 'succ_after>4')
        loss[kind]+=sf-x['spl']
    print(d, ' '.join('%s %.1f'%(k,100*v/n) for k,v in sorted(loss.items())))

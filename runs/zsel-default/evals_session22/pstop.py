import numpy as np, sys
r=np.genfromtxt(sys.argv[1]+'_steps.csv',delimiter=',',names=True,dtype=None,encoding=None)
ps=r['policy_stop']; ins=r['inside']==1; p=r['reach']
print('steps',len(r),'inside',ins.sum(),'policy_stop == reach share',np.mean(np.isclose(ps,p)))
def auc(s,y):
    o=np.argsort(s); ranks=np.empty(len(s)); ranks[o]=np.arange(len(s))
    n1=y.sum(); n0=len(y)-n1
    return (ranks[y].sum()-n1*(n1-1)/2)/(n1*n0)
print('AUC inside: policy_stop %.3f reach %.3f'%(auc(ps,ins),auc(p,ins)))
for q in [0.05,0.1,0.2,0.3,0.5,0.7]:
    s=ps>=q
    print('pstop>=%.2f steps %d inside-share %.2f'%(q,s.sum(),ins[s].mean() if s.sum() else 0))
print('quantiles inside',np.percentile(ps[ins],[25,50,75,90]),'outside',np.percentile(ps[~ins],[25,50,75,90,99]))

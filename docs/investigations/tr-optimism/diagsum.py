import json, glob, sys, numpy as np
pat = sys.argv[1]
files = sorted(glob.glob(f'/tmp/diag/results/{pat}.json'))
R = [json.load(open(f)) for f in files]
print(pat, len(R))
for i, t in enumerate([r['t'] for r in R[0]['rows']]):
    out = []
    for part in ('fail', 'succ'):
        d = [r['rows'][i]['diag'][part] for r in R if r['rows'][i]['diag'][part]]
        if not d: out.append(f'{part}: -'); continue
        st = sum(x['steps'] for x in d)
        w = lambda k: sum(x[k]*x['steps'] for x in d)/st
        hist = np.sum([x['action_hist'] for x in d], 0); hist = hist/hist.sum()
        out.append(f"{part}: steps={st:6d} untried/state={w('mean_untried'):.2f} has_untried={w('frac_state_has_untried'):.2f} greedy_untried={w('frac_greedy_untried'):.3f} acts={np.round(hist,2).tolist()}")
    up = np.mean([r['rows'][i]['untried_pairs'] for r in R]); sv = np.mean([r['rows'][i]['states_visited'] for r in R])
    qr = np.array([r['rows'][i]['q_range'] for r in R])
    pc = [r['rows'][i].get('policy_changed_by_conv') for r in R]
    print(t, f'untried_pairs={up:.0f} states_visited={sv:.0f} qmin={qr[:,0].mean():.2f} qmax={qr[:,1].mean():.2f} conv_changed={pc}'); print('   ', out[0]); print('   ', out[1])

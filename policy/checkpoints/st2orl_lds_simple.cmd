# its dataset (sha256 bc5a116be372...):
st2orl collect --scenario simple --transitions 500000 --seed 0 --perception tracker --max-range 3.5 --miss-prob 0.1 --out data/simple_lds.h5
# trained (update 12500, validation success 0.838, 1 torch thread):
st2orl train --dataset data/simple_lds.h5 --out runs/lds/st2orl_lds_mixed_simple_s0 --threads 1 --perceived --algo st2orl --tau 0.7 --seed 0 --updates 15000 --also-true
# evaluated on test cases 0-499:
st2orl evaluate --policy st2orl_lds --scenario simple --episodes 500 --json policy/checkpoints/st2orl_lds_simple.eval.json
st2orl evaluate --policy st2orl_lds --scenario simple --episodes 500 --perception tracker --max-range 3.5 --miss-prob 0.1 --json policy/checkpoints/st2orl_lds_simple.sensor.eval.json

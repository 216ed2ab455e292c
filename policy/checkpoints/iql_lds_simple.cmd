# its dataset (sha256 bc5a116be372...):
st2orl collect --scenario simple --transitions 500000 --seed 0 --perception tracker --max-range 3.5 --miss-prob 0.1 --out data/simple_lds.h5
# trained (update 17500, validation success 0.110, 1 torch thread):
st2orl train --dataset data/simple_lds.h5 --out runs/lds/iql_lds_mixed_simple_s0 --threads 1 --perceived --also-true --algo iql --seed 0 --updates 20000
# evaluated on test cases 0-499:
st2orl evaluate --policy iql_lds --scenario simple --episodes 500 --json policy/checkpoints/iql_lds_simple.eval.json
st2orl evaluate --policy iql_lds --scenario simple --episodes 500 --perception tracker --max-range 3.5 --miss-prob 0.1 --json policy/checkpoints/iql_lds_simple.sensor.eval.json

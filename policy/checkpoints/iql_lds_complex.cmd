# its dataset (sha256 b3193c208f1d...):
st2orl collect --scenario complex --transitions 500000 --seed 0 --perception tracker --max-range 3.5 --miss-prob 0.1 --out data/complex_lds.h5
# trained (update 20000, validation success 0.028, 1 torch thread):
st2orl train --dataset data/complex_lds.h5 --out runs/lds/iql_lds_mixed_complex_s0 --threads 1 --perceived --also-true --algo iql --seed 0 --updates 20000
# evaluated on test cases 0-499:
st2orl evaluate --policy iql_lds --scenario complex --episodes 500 --json policy/checkpoints/iql_lds_complex.eval.json
st2orl evaluate --policy iql_lds --scenario complex --episodes 500 --perception tracker --max-range 3.5 --miss-prob 0.1 --json policy/checkpoints/iql_lds_complex.sensor.eval.json

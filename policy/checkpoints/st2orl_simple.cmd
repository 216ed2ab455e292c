# its dataset (sha256 fa133789e958...):
st2orl collect --scenario simple --transitions 500000 --seed 0 --out data/simple.h5
# trained (update 15000, validation success 0.984, 1 torch thread):
st2orl train --algo st2orl --dataset data/simple.h5 --out runs/seeds/st2orl_simple_s1 --seed 1 --updates 15000 --threads 1
# evaluated on test cases 0-499:
st2orl evaluate --policy st2orl --scenario simple --episodes 500 --json policy/checkpoints/st2orl_simple.eval.json

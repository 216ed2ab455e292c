# its dataset (sha256 d8ad47db81e8...):
st2orl collect --scenario simple --transitions 500000 --seed 0 --perception laser --out data/simple_laser.h5
# trained (update 7500, validation success 0.830, 1 torch thread):
st2orl train --dataset data/simple_laser.h5 --out runs/laser/bc_laser_mixed_simple_s0 --threads 1 --perceived --also-true --algo bc --seed 0 --updates 20000
# evaluated on test cases 0-499:
st2orl evaluate --policy bc_laser --scenario simple --episodes 500 --json policy/checkpoints/bc_laser_simple.eval.json
st2orl evaluate --policy bc_laser --scenario simple --episodes 500 --perception laser --json policy/checkpoints/bc_laser_simple.sensor.eval.json

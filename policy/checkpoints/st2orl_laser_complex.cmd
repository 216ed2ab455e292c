# its dataset (sha256 f065e66ae304...):
st2orl collect --scenario complex --transitions 500000 --seed 0 --perception laser --out data/complex_laser.h5
# trained (update 15000, validation success 0.700, 1 torch thread):
st2orl train --dataset data/complex_laser.h5 --out runs/laser/st2orl_laser_mixed_complex_s0 --threads 1 --perceived --also-true --algo st2orl --tau 0.7 --seed 0 --updates 15000
# evaluated on test cases 0-499:
st2orl evaluate --policy st2orl_laser --scenario complex --episodes 500 --json policy/checkpoints/st2orl_laser_complex.eval.json
st2orl evaluate --policy st2orl_laser --scenario complex --episodes 500 --perception laser --json policy/checkpoints/st2orl_laser_complex.sensor.eval.json

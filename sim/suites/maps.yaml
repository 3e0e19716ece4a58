# The real-map suite: public maps nobody on this project drew (sim/worlds/README.md gives their sources and
# licences), each with the paper's robot setting it suits and how many cases to draw. `python -m scoutworker.sim.suite`
# samples the cases (seeded) and labels them with the ground-truth oracle; `scoutworker bench maps` runs them.
# resolution: metres per cell for MovingAI maps (map_server maps carry their own).
# leg_m: [min, max] straight distance between consecutive goals [m]; infeasible: how many infeasible cases.
# nav2_tb3_sandbox is not in the suite: nowhere in it can the real-setting worker (1.5 x 0.95 m) turn in place.
seed: 0
maps:
  - {name: aces, map: ../worlds/slam_aces.yaml, setting: real, goals: 2, cases: 3, infeasible: 1, leg_m: [8, 25]}
  - {name: room8, map: ../worlds/movingai_room-64-64-8.map, resolution: 1.0, setting: sim, goals: 2, cases: 2, infeasible: 1, leg_m: [10, 30]}
  - {name: room16, map: ../worlds/movingai_room-64-64-16.map, resolution: 0.6, setting: real, goals: 2, cases: 2, infeasible: 1, leg_m: [8, 25]}
  - {name: maze, map: ../worlds/movingai_maze-128-128-10.map, resolution: 0.5, setting: sim, goals: 2, cases: 2, infeasible: 0, leg_m: [10, 35]}
  - {name: random, map: ../worlds/movingai_random-64-64-10.map, resolution: 0.5, setting: real, goals: 3, cases: 2, infeasible: 1, leg_m: [6, 20]}
  - {name: berlin, map: ../worlds/movingai_Berlin_1_256.map, resolution: 1.0, setting: carla, goals: 2, cases: 2, infeasible: 0, leg_m: [40, 110]}
  - {name: paris, map: ../worlds/movingai_Paris_1_256.map, resolution: 1.0, setting: carla, goals: 2, cases: 1, infeasible: 0, leg_m: [40, 110]}
  - {name: lak303d, map: ../worlds/movingai_lak303d.map, resolution: 0.5, setting: sim, goals: 2, cases: 2, infeasible: 0, leg_m: [10, 35]}
  - {name: ost003d, map: ../worlds/movingai_ost003d.map, resolution: 0.5, setting: sim, goals: 2, cases: 1, infeasible: 1, leg_m: [10, 35]}
  - {name: ht_chantry, map: ../worlds/movingai_ht_chantry.map, resolution: 0.5, setting: sim, goals: 2, cases: 1, infeasible: 0, leg_m: [10, 35]}

# Strombom et al. (2014) collect-and-drive shepherding, each drone playing the rule on its own angular sector
# of the herd (herdctl.control.strombom; schema herdctl.control.config.StrombomConfig). Units in brackets;
# sources in parentheses: (Strombom) D. Strombom et al., "Solving the shepherding problem: heuristics for
# herding autonomous, interacting agents", J. R. Soc. Interface 11: 20140719, 2014; (Auletta) Auletta et
# al., "Herding stochastic autonomous agents via local control rules and online global target selection
# strategies", Autonomous Robots 46, 2022 (sector partitioning among herders); (herdctl) chosen here.
# Strombom's own values are in agent-step units (r_a = 2, shepherd step 1.5 x an agent's, the agents
# sensing the shepherd within r_s, tens of r_a); herdctl's cows sense a drone within only 1.1 m
# (env.cattle.drone_repulsion_radius), so the offsets that must reach the cows are set in metres here.
name: strombom               # which controller this group entry builds

mode: auto                   # auto: drive with task=drive, else encircle; encircle: each drone rings its sector
                             # (the paper's task); drive: the drone behind the herd drives it to the task's goal
                             # paddock (env.goal), the others flank (Strombom's drive)
agent_distance: null         # [m] r_a, the agents' interaction distance (Strombom: r_a); null: env.cattle.lattice_distance
collect_threshold: null      # [m] f(N): collect while a sector's furthest cow is beyond this from the GCM; null: r_a N^(2/3) (Strombom)
collect_offset: 0.8          # [m] collecting point behind that cow, seen from the GCM (Strombom: r_a; herdctl: inside the cows' 1.1 m reaction)
drive_distance: null         # [m] least hold radius from the GCM; null: r_a sqrt(N) (Strombom: the driving distance; the driver
                             # itself stands collect_offset behind the herd's back, as herdctl's cows react within 1.1 m only)
hold_margin: 1.5             # [m] a holding drone stays at least this beyond its sector's furthest cow (herdctl)
stop_distance: 0.6           # [m] within this of a cow a drone stops closing on it (Strombom: the shepherd stops near agents; herdctl value)
drive_arc: 2.0944            # [rad] mode=drive: the drones spread over this arc behind the herd, seen from the goal,
                             # each just behind the herd's edge on its bearing (120 deg; Pierson and Schwager, IEEE T-RO
                             # 34(2), 2018: herders on an arc behind the herd; 0: one driver, the others flank, herdctl)
gain: 1.0                    # [1/s] commanded velocity per metre of polar position error (herdctl)
max_speed: 1.5               # [m/s] top commanded speed, <= env.drone.max_speed (herdctl; Strombom: 1.5 x the agents' step)

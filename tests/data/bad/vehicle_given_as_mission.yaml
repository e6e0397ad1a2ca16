# The AUV of Chyba & Haberkorn, "Optimization techniques for autonomous underwater
# vehicles: a practical point of view" (Univ. of Hawaii, c. 2006). SI units, radians.
name: paper-auv
mass: 120.9091                      # kg
gravity: 9.81                       # m/s^2 (not stated in the paper; reproduces its results)
net_buoyancy: 38.0                  # B - W in N (positively buoyant)
inertia: [[6.8, 0, 0], [0, 7.2, 0], [0, 0, 9.1]]   # I_0 about the body origin, kg m^2
center_of_gravity: [0, 0, 5.64e-4]                 # r_G, m, body frame
center_of_buoyancy: [0, 0, 8.1e-4]                 # r_B, m, body frame
added_mass: [-60.45455, -60.45455, -60.45455, 0, 0, 0]   # X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot (= -m/2)
damping_linear: [0, 0, 0, -50, -50, -50]                 # X_u, Y_v, Z_w, K_p, M_q, N_r
damping_quadratic: [-150, -150, -150, -100, -100, -100]  # X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr
thrust_min: [-20, -20, -20, -5, -5, -5]                  # N, N, N, N m, N m, N m
thrust_max: [20, 20, 50, 5, 5, 5]

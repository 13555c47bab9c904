# A panicking herd: the still herd, but a cow whose flight zone a drone enters deeply bolts: it flees
# straight away from the drone at a flight speed that rises sharply with the drone's closeness, whatever its
# neighbours do (herdctl.world.cattle.Herd). A handler at the edge of the flight zone moves cattle calmly; one
# deep inside it makes them run or bolt (Grandin, "Behavioral principles of livestock handling", Professional
# Animal Scientist 5(2):1-11, 1989; Grandin, "Understanding flight zone and point of balance", grandin.com).
# Cattle leave a handler at several times their walking speed (flight speed tests: Burrow, Seifert, Corbet
# 1988, Proc. Aust. Soc. Anim. Prod. 17:154-157). The flight zone here is the still herd's reaction radius,
# env.cattle.drone_repulsion_radius (1.1 m, the authors' danger range), scaled as the authors scale their
# cattle (0.2 m/s calm top speed); Grandin's feedlot cattle keep 1.5-7.6 m. Keys not set here are the
# still herd's (still.yaml).
defaults:
  - still
  - _self_
name: panic
panic:
  enabled: true
  flight_speed: 1.0         # [m/s] 5x the calm top speed (flight at several times walking speed: Burrow et
                            #   al. 1988), below the drones' 2.5 m/s so a drone can still head a bolting cow
                            #   (herdctl's value)
  radius: 0.8               # [m] halfway to flight_speed with a drone this close: deep inside the 1.1 m flight
                            #   zone, where Grandin's cattle bolt (herdctl's value)
  sharpness: 0.1            # [m] the rise from 10 % to 90 % of the way spans 0.44 m: sharp, as the issue asks
                            #   (herdctl's value)
  response_time: 0.2        # [s] a bolting cow reaches its flight speed within about this, faster than the
                            #   herd's velocity consensus (1 / c2a = 0.29 s) can hold it back (herdctl's value)

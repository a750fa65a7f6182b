"""The supply side: ISO 6358 port flow (eqs. 1-4), the supply parameters and chamber state (eq. 5),
supply effects (valves, tubes, leaks, heat exchange), input histories, and the integrations built on
them: the isometric step response (Table 1), the actuator driving a load, the replay of a recorded run
and the batched, compiled step responses and replays of many runs or designs."""

"""Sensor models of the thesis's robot (Sec. 2.1.2, 4.3, 4.7): one module per sensor.

``encoder``
    wheel encoders: quantised counts, imperfections, time-stamped edges;
``gyro``
    yaw-rate gyroscope: constant random bias, Gauss-Markov scale-factor error,
    white noise, saturation (Eq. 9-11);
``northstar``
    the Northstar IR beacon system: projectors, ceiling spots, detector, room hand-off;
``sonar``
    the Pioneer 3-DX's eight front sonars, with a 2D ray caster for wall obstacles.

Each model keeps its parameters in one frozen dataclass and takes a
``numpy.random.Generator``; import the submodule you need, e.g.
``from indoorloc.sensors.gyro import Gyro, GyroParams``.
"""

# How `fixturegen import` reads the logger's CSV: a sample counter at 102.4 Hz, the accelerometer in
# m/s^2, the gyros in deg/s, and the test sections from a list of start/end rows.
kind: columns
name: handheld_logger
sample: {column: PacketCounter, rate: 102.4 Hz, wrap: 65536}
accelerometer: {columns: [Acc_X, Acc_Y, Acc_Z], unit: m/s^2}
gyroscope: {columns: [Gyr_X, Gyr_Y, Gyr_Z], unit: deg/s}
tests: {file: sections.csv}

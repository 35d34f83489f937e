# Example parameters of the gyro_sim node (node name: gyro_sim).
#
#   ros2 run gyro_sim node --ros-args --params-file $(ros2 pkg prefix gyro_sim)/share/gyro_sim/config/gyro_sim.params.yaml
#   gyro-sim-node --ros-args --params-file ros_node/config/gyro_sim.params.yaml -p rate_hz:=1000.0
#
# Units are SI unless the name says otherwise. Write floats with a decimal point
# (10.0, not 10): a parameter declared as double rejects an integer.
# (ro) = read-only, fixed at start; everything else can be changed at run time with
# `ros2 param set /gyro_sim NAME VALUE`: the change is validated by the emulator core
# (e.g. v_dc at or beyond pull-in, quality_factor <= 0 are rejected with the reason)
# and applied without a restart (the emulator is rebuilt, the stamp grid kept).
# The full table with ranges is in ros_node/params.py (`python -m ros_node.params`).
gyro_sim:
  ros__parameters:
    rate_hz: 400.0            # (ro) /imu output rate [Hz]
    axes: 3                   # (ro) 3 = x, y, z; 1 = x only
    seed: 0                   # noise generator seed [-]
    device_preset: ""         # (ro) paper_air | paper_vacuum | consumer_1deg_rt_h | tactical_0p1deg_rt_h | FILE; "" = Table 1 in air
    device_params_file: ""    # DeviceParams.from_file YAML/JSON (SI); "" = built-in Table 1 device
    v_dc: 10.0                # DC bias voltage [V], below pull-in (27.9 V for the Table 1 device)
    v_dc_drive: 0.0           # DC bias of the drive electrode alone [V]; 0.0 = v_dc
    v_dc_sense: 0.0           # DC bias of the sense electrode alone [V]; 0.0 = v_dc (gyro-sim modes --match)
    v_ac: 0.0                 # AC drive amplitude [V]; 0.0 = derived from drive_amplitude_fraction
    drive_amplitude_fraction: 0.05  # drive amplitude target, fraction of the gap [-]
    quality_factor: 200.0     # mechanical Q of drive and sense modes [-], > 0.5
    drive_mode: open_loop     # open_loop | closed_loop (PLL + AGC)
    mode_matching: "off"      # off | auto: a loop tunes the stiffer plane's bias onto the match (pilot); quoted: YAML 1.1 reads off as false
    quadrature_nulling: "off" # off | on: a DC voltage on diagonal electrodes cancels the cross-coupling at run time
    temperature_k: 300.0      # device temperature at start; with temperature_input param the ambient [K]
    thermal_time_constant_s: 0.0  # lag of the device temperature behind the ambient [s]; 0 = none
    temperature_input: param  # (ro) param = temperature_k; topic = sensor_msgs/Temperature on temperature (degC)
    acceleration_input: none  # (ro) none | imu (imu_truth's linear_acceleration) | accel_cmd (Vector3Stamped, m/s^2)
    cross_section_skew_rad: 0.0     # beam cross-section shear angle: quadrature [rad]
    demod_phase_error_rad: 0.0      # demodulator reference phase error [rad]
    feedthrough_capacitance_f: 0.0  # drive-to-pickoff feedthrough [F]
    vibration_m_s2: 0.0       # vibration tone amplitude [m/s^2]
    vibration_frequency_hz: 0.0  # its frequency [Hz]; 0.0 = the drive frequency
    vibration_axis: "y"       # its body axis (quoted: YAML 1.1 reads a bare y as true)
    thermomechanical_noise: true
    noise: physical           # physical | off (no random source, deterministic) | ieee_only (errors.* only)
    lpf_cutoff_hz: 50.0       # demodulator low-pass cut-off [Hz], below rate_hz / 2
    lpf_order: 4              # Butterworth order [-]
    omega_cache_tol: 0.05     # rate change that rebuilds the exact discretisation; below it first-order Coriolis correction [rad/s]
    errors:                   # IEEE-952 error model on top of the physical noise (0 = off)
      arw: 0.0                # angle random walk [rad/s/sqrt(Hz)]
      bias_instability: 0.0   # [rad/s]
      rrw: 0.0                # rate random walk [rad/s/sqrt(s)]
      turn_on_bias: 0.0       # sigma, drawn once per start [rad/s]
      scale_factor_sigma_ppm: 0.0  # sigma per axis [ppm]
      range: 34.9             # measurement range, saturation beyond [rad/s] (2000 deg/s)
      quantization: 0.0       # output quantum [rad/s]
    accel_model: none         # (ro) linear_acceleration of /imu: none (unknown, REP-145) | passthrough | noisy
                              # (the acceleration_input truth through the IEEE-1293 terms accel.*: vrw,
                              # bias_instability, random_walk, turn_on_bias, scale_factor_sigma_ppm,
                              # misalignment, cross_axis, range, quantization; default: the device_preset's grade)
    frame_id: imu_link        # header.frame_id of /imu
    input_type: cmd           # (ro) cmd = Vector3Stamped on angular_rate_cmd; imu = Imu on imu_truth
    input_topic: ""           # (ro) "" = the default topic of input_type
    input_timeout_s: 0.5      # older input is stale [s]
    stale_policy: hold        # hold = keep last rate; zero = true rate 0 while stale
    input_limit_policy: clamp # beyond the validity domain: clamp = to the edge; reject = hold last valid
    max_catchup_s: 0.5        # further behind than this: skip ahead, count dropped samples [s]
    compute_ahead_s: 0.0005   # (ro) emulate each sample this long before its stamp, publish at the stamp [s]
    diagnostics_period_s: 1.0 # (ro) /diagnostics period [s]
    record: false             # (ro) record the run to MCAP
    record_dir: recordings    # (ro) where recordings go
    record_min_free_mb: 100.0 # (ro) stop recording cleanly below min(this, 5 % of the disk) free [MB]
    record_max_duration_s: 0.0 # (ro) split into <base>_<k>.mcap pieces of this length; 0 = one file [s]
    record_max_size_mb: 0.0   # (ro) split into pieces of about this size; 0 = no size limit [MB]
    sample_clock_ppm: 0.0     # (ro) sensor clock offset: node-time period 1/(rate_hz (1 + ppm 1e-6)) [ppm]
    stamp_source: sample_time # (ro) sample_time = grid time; receive_time = + latency_s + jitter, published then
    latency_s: 0.0            # (ro) receive_time: fixed latency [s]
    latency_jitter_s: 0.0     # (ro) receive_time: mean of the exponential jitter [s]
    publish_batch: 1          # (ro) samples per burst (FIFO driver), published every publish_batch periods
    lifecycle: false          # (ro) managed node: configure / activate through lifecycle_msgs services

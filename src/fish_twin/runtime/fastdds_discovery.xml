<?xml version="1.0" encoding="UTF-8" ?>
<!-- fish_twin's Fast DDS participant profile: faster discovery, nothing else changed.
     Measured here (25 spawns of a publisher each): with the defaults a new participant's first
     message arrived after up to 2.35 s (6 of 25 over 1 s: a missed initial announcement waits
     for the 3 s lease announcement); with this profile at most 0.48 s. Applied by the launcher,
     TwinClient and the tests via FASTDDS_DEFAULT_PROFILES_FILE unless you set your own file. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="fish_twin_discovery" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>20</count>
              <period><sec>0</sec><nanosec>20000000</nanosec></period>
            </initialAnnouncements>
            <leaseAnnouncement><sec>0</sec><nanosec>200000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>

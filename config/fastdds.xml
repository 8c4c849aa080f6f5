<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS settings of the crane's node graph (./crane sets FASTRTPS_DEFAULT_PROFILES_FILE to
  this file unless you set it yourself).

  A participant that dies without saying goodbye (a node killed with SIGKILL, a crashed
  recorder) stays matched until its lease runs out, and every reliable writer keeps sending to
  it meanwhile: measured here, publishing at 2 kHz cost three to four times the CPU while a
  killed reader was still matched. Fast DDS's default lease is 20 s; with 3 s (and an
  announcement every 0.5 s, six per lease) a dead node is forgotten within 3 s.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="crane_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>3</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>

<?xml version="1.0" encoding="UTF-8" ?>
<!--
  body_tracker's Fast DDS profile: DDS traffic never leaves this machine.
  UDP only on 127.0.0.1 plus shared memory, no other interface (as in
  ../shared/ros/fastdds_loopback.xml).  Camera images are about 1 MB each, larger
  than Fast DDS's default 512 KB shared-memory segment and its default socket
  buffers, so without the sizes below they travel as UDP fragments and a burst of
  frames loses most of them; here the segment holds several frames per participant.
  With ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, rmw_fastrtps adds a default shared-memory
  and UDP transport of its own to these.  Kept on shared memory: user traffic on UDP alone
  (a defaultUnicastLocatorList on 127.0.0.1) lost no image either, but took about 58
  datagrams per 1 MB image and twice the publisher's CPU, and it recovered from
  synchronizer restarts no better.  What a killed process leaves in /dev/shm the
  nodes clean up themselves (body_tracker.rosenv: remove_stale_segments,
  release_orphaned_ports).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      <sendBufferSize>8388608</sendBufferSize>
      <receiveBufferSize>8388608</receiveBufferSize>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>shm</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="loopback_only" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>loopback_udp</transport_id>
        <transport_id>shm</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>

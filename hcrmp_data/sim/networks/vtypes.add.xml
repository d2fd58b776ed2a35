<!-- Vehicle types shared by every scenario. speedDev="0": desired speeds come only from our seeded
     generator (per-vehicle speedFactor), never from SUMO's own draw (SUMO-NOTES). -->
<additional>
    <vType id="car" vClass="passenger" length="4.5" width="1.8" minGap="2.5" accel="2.6" decel="4.5"
           emergencyDecel="9.0" sigma="0.2" tau="1.0" speedFactor="1.0" speedDev="0" maxSpeed="40"/>
    <vType id="truck" vClass="passenger" length="10.0" width="2.4" minGap="2.5" accel="1.3" decel="4.0"
           emergencyDecel="7.0" sigma="0.2" tau="1.2" speedFactor="1.0" speedDev="0" maxSpeed="30"/>
    <!-- the remote-controlled ego, its lane shadow, and other vehicles we place ourselves -->
    <vType id="ego" vClass="passenger" length="4.5" width="1.8" minGap="0" speedDev="0" maxSpeed="40"/>
    <vType id="shadow" vClass="passenger" length="4.5" width="1.8" minGap="0" speedDev="0" maxSpeed="40"/>
    <vType id="obstacle" vClass="passenger" length="4.5" width="1.8" minGap="0" speedDev="0" maxSpeed="40"/>
    <vType id="pedestrian_proxy" vClass="passenger" length="0.6" width="0.6" minGap="0" speedDev="0" maxSpeed="40"/>
</additional>

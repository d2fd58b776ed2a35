<?xml version="1.0" encoding="UTF-8"?>

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="0.00,-1000.00,1300.00,6.40" origBoundary="0.00,-1000.00,1300.00,6.40" projParameter="!"/>

    <edge id=":drop_0" function="internal">
        <lane id=":drop_0_0" index="0" speed="25.00" length="8.00" shape="446.00,1.60 454.00,1.60"/>
        <lane id=":drop_0_1" index="1" speed="25.00" length="8.00" shape="446.00,4.80 454.00,4.80"/>
    </edge>
    <edge id=":merge_0" function="internal">
        <lane id=":merge_0_0" index="0" speed="20.84" length="3.08" shape="298.50,-1.68 301.58,-1.60"/>
    </edge>
    <edge id=":merge_1" function="internal">
        <lane id=":merge_1_0" index="0" speed="25.00" length="3.08" shape="298.50,1.60 301.58,1.60"/>
        <lane id=":merge_1_1" index="1" speed="25.00" length="3.08" shape="298.50,4.80 301.58,4.80"/>
    </edge>

    <edge id="accel" from="merge" to="drop" priority="-1">
        <lane id="accel_0" index="0" speed="25.00" length="144.42" acceleration="1" shape="301.58,-1.60 446.00,-1.60"/>
        <lane id="accel_1" index="1" speed="25.00" length="144.42" shape="301.58,1.60 446.00,1.60"/>
        <lane id="accel_2" index="2" speed="25.00" length="144.42" shape="301.58,4.80 446.00,4.80"/>
    </edge>
    <edge id="depot" from="depot0" to="depot1" priority="-1">
        <lane id="depot_0" index="0" speed="25.00" length="60.00" shape="0.00,-1001.60 60.00,-1001.60"/>
    </edge>
    <edge id="main_in" from="start" to="merge" priority="-1">
        <lane id="main_in_0" index="0" speed="25.00" length="298.50" shape="0.00,1.60 298.50,1.60"/>
        <lane id="main_in_1" index="1" speed="25.00" length="298.50" shape="0.00,4.80 298.50,4.80"/>
    </edge>
    <edge id="main_out" from="drop" to="end" priority="-1">
        <lane id="main_out_0" index="0" speed="25.00" length="846.00" shape="454.00,1.60 1300.00,1.60"/>
        <lane id="main_out_1" index="1" speed="25.00" length="846.00" shape="454.00,4.80 1300.00,4.80"/>
    </edge>
    <edge id="ramp" from="ramp0" to="merge" priority="-1" shape="100.00,-36.00 230.00,-3.50 300.00,0.00">
        <lane id="ramp_0" index="0" speed="16.67" length="202.20" shape="100.39,-37.55 230.24,-5.09 298.50,-1.68"/>
    </edge>

    <junction id="depot0" type="dead_end" x="0.00" y="-1000.00" incLanes="" intLanes="" shape="0.00,-1000.00 0.00,-1003.20"/>
    <junction id="depot1" type="dead_end" x="60.00" y="-1000.00" incLanes="depot_0" intLanes="" shape="60.00,-1003.20 60.00,-1000.00"/>
    <junction id="drop" type="priority" x="450.00" y="6.40" incLanes="accel_0 accel_1 accel_2" intLanes=":drop_0_0 :drop_0_1" shape="454.00,6.40 454.00,-0.00 450.97,-0.83 449.03,-2.37 447.79,-2.96 446.00,-3.20 446.00,6.40">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="end" type="dead_end" x="1300.00" y="6.40" incLanes="main_out_0 main_out_1" intLanes="" shape="1300.00,-0.00 1300.00,6.40"/>
    <junction id="merge" type="priority" x="300.00" y="6.40" incLanes="ramp_0 main_in_0 main_in_1" intLanes=":merge_0_0 :merge_1_0 :merge_1_1" shape="301.58,6.40 301.58,-3.20 298.58,-3.27 298.42,-0.08 298.50,-0.00 298.50,6.40">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="ramp0" type="dead_end" x="100.00" y="-36.00" incLanes="" intLanes="" shape="100.00,-36.00 100.78,-39.10"/>
    <junction id="start" type="dead_end" x="0.00" y="6.40" incLanes="" intLanes="" shape="0.00,6.40 0.00,-0.00"/>

    <connection from="accel" to="main_out" fromLane="1" toLane="0" via=":drop_0_0" dir="s" state="M"/>
    <connection from="accel" to="main_out" fromLane="2" toLane="1" via=":drop_0_1" dir="s" state="M"/>
    <connection from="main_in" to="accel" fromLane="0" toLane="1" via=":merge_1_0" dir="s" state="M"/>
    <connection from="main_in" to="accel" fromLane="1" toLane="2" via=":merge_1_1" dir="s" state="M"/>
    <connection from="ramp" to="accel" fromLane="0" toLane="0" via=":merge_0_0" dir="s" state="M"/>

    <connection from=":drop_0" to="main_out" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":drop_0" to="main_out" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":merge_0" to="accel" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":merge_1" to="accel" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from=":merge_1" to="accel" fromLane="1" toLane="2" dir="s" state="M"/>

</net>

<!-- explicit lane connections: ramp -> acceleration lane; mainline lanes straight on; the acceleration lane ends. -->
<connections>
    <connection from="ramp" to="accel" fromLane="0" toLane="0"/>
    <connection from="main_in" to="accel" fromLane="0" toLane="1"/>
    <connection from="main_in" to="accel" fromLane="1" toLane="2"/>
    <connection from="accel" to="main_out" fromLane="1" toLane="0"/>
    <connection from="accel" to="main_out" fromLane="2" toLane="1"/>
</connections>

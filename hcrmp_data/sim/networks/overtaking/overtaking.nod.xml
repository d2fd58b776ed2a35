<!-- overtaking: one-way two-lane road along +x; lanes span y in [0, 6.4] (lane 0 is the right lane). -->
<nodes>
    <node id="start" x="0" y="6.4" type="priority"/>
    <node id="end" x="1600" y="6.4" type="priority"/>
    <!-- the depot: a disconnected stub far away where helper vehicles wait (see sim/sumo.py) -->
    <node id="depot0" x="0" y="-1000"/>
    <node id="depot1" x="60" y="-1000"/>
</nodes>

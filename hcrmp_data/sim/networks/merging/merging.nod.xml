<!-- merging: a two-lane motorway along +x (lanes y in [0, 6.4]) joined at "merge" by a one-lane on-ramp
     from the lower left; between "merge" and "drop" the ramp continues as an acceleration lane
     (lane 0, y in [-3.2, 0]) that ends at "drop": the ego must merge before x = 450. -->
<nodes>
    <node id="start" x="0" y="6.4" type="priority"/>
    <node id="merge" x="300" y="6.4" type="priority"/>
    <node id="drop" x="450" y="6.4" type="priority"/>
    <node id="end" x="1300" y="6.4" type="priority"/>
    <node id="ramp0" x="100" y="-36" type="priority"/>
    <node id="depot0" x="0" y="-1000"/>
    <node id="depot1" x="60" y="-1000"/>
</nodes>

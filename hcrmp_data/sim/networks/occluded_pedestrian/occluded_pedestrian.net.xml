<?xml version="1.0" encoding="UTF-8"?>

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="0.00,-1000.00,800.00,6.40" origBoundary="0.00,-1000.00,800.00,6.40" projParameter="!"/>

    <edge id="depot" from="depot0" to="depot1" priority="-1">
        <lane id="depot_0" index="0" speed="13.89" length="60.00" shape="0.00,-1001.60 60.00,-1001.60"/>
    </edge>
    <edge id="road" from="start" to="end" priority="-1">
        <lane id="road_0" index="0" speed="13.89" length="800.00" shape="0.00,1.60 800.00,1.60"/>
        <lane id="road_1" index="1" speed="13.89" length="800.00" shape="0.00,4.80 800.00,4.80"/>
    </edge>

    <junction id="depot0" type="dead_end" x="0.00" y="-1000.00" incLanes="" intLanes="" shape="0.00,-1000.00 0.00,-1003.20"/>
    <junction id="depot1" type="dead_end" x="60.00" y="-1000.00" incLanes="depot_0" intLanes="" shape="60.00,-1003.20 60.00,-1000.00"/>
    <junction id="end" type="dead_end" x="800.00" y="6.40" incLanes="road_0 road_1" intLanes="" shape="800.00,-0.00 800.00,6.40"/>
    <junction id="start" type="dead_end" x="0.00" y="6.40" incLanes="" intLanes="" shape="0.00,6.40 0.00,-0.00"/>

</net>

<additional>
    <route id="main" edges="road"/>
    <route id="depot" edges="depot"/>
</additional>
